"""The balance layer (issue 7, :mod:`simglove.sim.balance`): stance detection, the layer in the
physical loop, and what it achieves so far with the assist off (see docs/physics.md, Balance)."""

from __future__ import annotations

import numpy as np
import pytest

from simglove.body import retarget_motion
from simglove.motion.gait import builtin_walk
from simglove.sim.balance import BalanceConfig, balance_reference
from simglove.sim.physical import play_physical


@pytest.fixture(scope="module")
def walk():
    return retarget_motion(builtin_walk(duration=3.0))


def _fall_time(rec) -> float | None:
    f = rec.extras["fallen"]
    return float(np.argmax(f > 0) / rec.fps) if f.any() else None


def test_stance_alternates_on_the_builtin_walk(walk):
    h, ref = walk
    T = ref.n_frames
    br = balance_reference(h, np.asarray(ref.qpos), ref.fps, np.arange(T, dtype=np.float64))
    st = br.stance
    assert st.shape == (T, 2) and np.all((st >= 0) & (st <= 1))
    # Some foot stands most of the time, and each foot both stands and swings.
    assert np.mean(st.max(axis=1) > 0.5) > 0.7
    for k in range(2):
        assert np.mean(st[:, k] > 0.9) > 0.2 and np.mean(st[:, k] < 0.1) > 0.2
    # The smoothed course keeps the clip's mean speed, not its intra-step swings.
    v = np.linalg.norm(br.com_vel[:, :2], axis=1)
    assert 1.0 < np.median(v) < 1.6 and np.std(v[30:-30]) < 0.3


def test_balance_layer_logs_offsets_and_keeps_targets(walk):
    h, ref = walk
    rec = play_physical(h, ref, assist="off", balance=True, seconds=0.5)
    off = rec.extras["balance_offset"]
    assert off.shape == (rec.n_frames, len(h.hinge_qpos))
    assert np.all(np.isfinite(off)) and np.abs(off).max() > 0
    plain = play_physical(h, ref, assist="off", seconds=0.5)
    assert "balance_offset" not in plain.extras


def test_balance_outlasts_plain_servos_assist_off(walk):
    h, ref = walk
    # The foundation's servos (no swing clearance either: the balance layer has its own).
    plain = _fall_time(play_physical(h, ref, assist="off", swing_clearance=False))
    bal = _fall_time(play_physical(h, ref, assist="off", balance=True))
    assert plain is not None and plain < 1.0  # the foundation's servos alone fall at ~0.6 s
    # Measured: no fall in the 3 s clip (the 20 s walk falls at ~7 s, docs/physics.md).
    assert bal is None or bal > 2.0 * plain


def test_balance_config_and_push_are_accepted(walk):
    h, ref = walk
    cfg = BalanceConfig(cd=0.2, cv=0.2)
    a = play_physical(h, ref, assist="off", balance=cfg, seconds=1.0, stop_on_fall=False)
    b = play_physical(h, ref, assist="off", balance=cfg, seconds=1.0, stop_on_fall=False,
                      push=(0.4, 0.2, (200.0, 0.0, 0.0)))
    # The 200 N push moves the pelvis forward against the unpushed run.
    assert b.qpos[-1, 0] > a.qpos[-1, 0] + 0.02


@pytest.mark.parametrize("kind", ["walk", "zigzag", "turn"])
def test_random_seeds_raise_nothing(kind):
    """A few of bench/bench_balance.py's robustness seeds (cadence and stride ±30 %): no exception."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from bench_balance import seed_motion

    for seed in (1, 2):
        h, ref = retarget_motion(seed_motion(kind, seed, duration=2.0))
        rec = play_physical(h, ref, assist="off", balance=True)
        assert np.all(np.isfinite(rec.qpos))


@pytest.mark.parametrize("force", [(200.0, 0.0, 0.0), (-200.0, 0.0, 0.0), (0.0, 200.0, 0.0)])
def test_200n_push_mid_walk_is_survived(walk, force):
    """Issue 7: a 200 N push of 0.2 s at the pelvis mid-walk (here at 1 s of the 3 s built-in walk,
    the span the layer stands today; at 2 s of a 5 s walk the run falls at 4.53 s, unpushed 4.52)."""
    h, ref = walk
    rec = play_physical(h, ref, assist="off", balance=True, push=(1.0, 0.2, force))
    assert _fall_time(rec) is None
