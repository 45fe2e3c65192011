"""Shared test fixtures: the read-only ``../shared`` folder (CMU clips, protocol notes) and the captured
built-in walk."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SIMGLOVE_SHARED", REPO.parent / "shared"))
MOCAP = SHARED / "mocap"
CMU_CLIPS = ("07_01.bvh", "08_10.bvh")


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """``../shared/mocap``; tests that need it skip with a reason when it is absent."""
    if not all((MOCAP / c).is_file() for c in CMU_CLIPS):
        pytest.skip(f"shared CMU clips not found in {MOCAP} (set SIMGLOVE_SHARED to the shared folder)")
    return MOCAP


@pytest.fixture(scope="session", params=CMU_CLIPS)
def cmu_clip(request: pytest.FixtureRequest, mocap_dir: Path) -> Path:
    """Each shared CMU walk in turn."""
    return mocap_dir / request.param


@pytest.fixture(scope="session")
def walk_take_capture():
    """``(base, take, capture)``: the built-in walk prepared as a base, the virtual hand's mimic take of
    it and their capture (the mapping most edit tests play through; built once per session)."""
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, glove_take, prepare_base

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    take = glove_take("virtual:mimic-walk", base=base)
    return base, take, capture_stage(base, take)


@pytest.fixture(scope="session")
def walk_capture(walk_take_capture):
    """``(base, capture)`` of :func:`walk_take_capture`."""
    base, _, cap = walk_take_capture
    return base, cap


def _box_feet(T: int, z: float = 0.0):
    """(T, 2, 8, 3) corners of two flat 20 x 8 x 6 cm feet, soles at height ``z`` (m), 30 cm apart (left
    at +y), standing still: the metrics tests' constructed cases."""
    import numpy as np

    c = np.array([[x, y, h] for x in (-0.1, 0.1) for y in (-0.04, 0.04) for h in (0.0, 0.06)])
    feet = np.stack([c + np.array([0.0, 0.15, 0.0]), c + np.array([0.0, -0.15, 0.0])])
    out = np.repeat(feet[None], T, axis=0)
    out[..., 2] += z
    return out


@pytest.fixture(scope="session")
def box_feet():
    """:func:`_box_feet`, the builder of two flat feet's corners ``(T, 2, 8, 3)`` (m)."""
    return _box_feet
