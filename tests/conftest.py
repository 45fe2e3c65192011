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
def walk_capture():
    """``(base, capture)``: the built-in walk prepared as a base and captured with the virtual hand's mimic
    take (the mapping most edit tests play through; built once per session)."""
    from simglove.motion.gait import builtin_walk
    from simglove.pipeline import CAPTURE_SECONDS, capture_stage, glove_take, prepare_base

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    return base, capture_stage(base, glove_take("virtual:mimic-walk", base=base))
