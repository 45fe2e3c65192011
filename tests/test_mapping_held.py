"""The flex the mapping curves read: held monotone within each half-cycle (``DelayedPhase.x_held``)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.mapping.online import DelayedPhase

COUNT = 1.0 / 63.0


def _feed(x: np.ndarray, t: np.ndarray, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, DelayedPhase]:
    """(x, x_held, rising) of each delayed moment, by ``push`` or one ``push_block``."""
    d = DelayedPhase()
    if path == "block":
        pb = d.push_block(x, t)
        return np.array(pb.x), np.array(pb.x_held), np.array(pb.rising), d
    rows = []
    for k in range(t.size):
        d.push(float(x[k]), float(t[k]))
        rows.append((d.x, d.x_held, d.direction == "rising"))
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, 2].astype(bool), d


def _triangle(t: np.ndarray) -> np.ndarray:
    """A 1 Hz triangle between 0.25 and 0.55: tips at 0.5 s + k, pits at k."""
    u = t % 1.0
    return 0.25 + 0.3 * np.where(u < 0.5, 2 * u, 2 - 2 * u)


def test_a_creep_below_the_hysteresis_is_held_through() -> None:
    """A finger falling from its tip at 1.5 s stalls at 1.65 s and creeps up by one count at 1.75-1.92 s
    (a reversal under the tracker's 1.2 counts): no extremum is dated there, so the half-cycle goes on,
    and the held flex stays at the lowest value so far while the flex itself creeps up; after the next
    dated pit (2 s) it follows the rising flex."""
    t = np.arange(200) / 60.0
    x = _triangle(t)
    v = _triangle(np.array([1.65]))[0]
    x[(t >= 1.65) & (t < 1.75)] = v
    x[(t >= 1.75) & (t < 1.92)] = v + COUNT
    x = np.round(x / COUNT) * COUNT
    for path in ("push", "block"):
        xs, held, up, d = _feed(x, t, path)
        tips = [a for a, r in d._flips if r == "falling"]
        assert not any(1.6 < a < 1.95 for a, _ in d._flips), (path, d._flips)  # no extremum in the stall
        assert any(abs(a - 1.5) < 0.05 for a in tips), (path, tips)
        delay = d.delay
        moment = t[np.maximum(np.arange(t.size) - delay, 0)]  # the delayed moments' times
        fall = (moment > 1.55) & (moment < 1.9)
        assert not up[fall].any()
        assert np.all(np.diff(held[fall]) <= 0), path  # never back up the falling curve
        crept = fall & (xs > held + 0.5 * COUNT)
        assert crept.sum() >= 5, path  # the flex did creep up, and was held
        assert np.max(xs[fall] - held[fall]) < 1.5 * COUNT
        rise = (moment > 2.1) & (moment < 2.4)
        assert up[rise].all() and np.all(np.diff(held[rise]) >= 0)
        np.testing.assert_array_equal(held[rise], xs[rise])  # a clean rise: nothing to hold


def test_nothing_is_held_before_the_first_extremum() -> None:
    """Before the tracker has dated an extremum, its direction is a guess: the held flex is the flex (a
    first version held the guess, "rising", through a falling start, and the capture's first second
    mapped 15° off)."""
    t = np.arange(60) / 60.0
    x = np.round((0.55 - 0.25 * t) / COUNT) * COUNT  # falling from the start, no extremum yet
    for path in ("push", "block"):
        xs, held, _, d = _feed(x, t, path)
        assert not d._flips
        np.testing.assert_array_equal(held, xs)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=30, max_size=300), st.integers(10, 50))
def test_held_flex_is_monotone_in_each_run_and_starts_from_the_flex(steps: list[int], start: int) -> None:
    """Any quantised signal: within each run of one direction after the first dated extremum, the held
    flex is the flex's running maximum (rising) or minimum (falling) since the run began; before that
    extremum it is the flex; push and block agree exactly."""
    x = np.clip(start + np.cumsum(steps), 0, 63) * COUNT
    t = np.arange(x.size) / 60.0
    d = DelayedPhase()
    xs, held, up, known = [], [], [], []
    for k in range(t.size):
        d.push(float(x[k]), float(t[k]))
        xs.append(d.x)
        held.append(d.x_held)
        up.append(d.direction == "rising")
        known.append(d.ready and any(a <= d.t for a, _ in d._flips))
    _, hb, _, _ = _feed(x, t, "block")
    np.testing.assert_array_equal(np.array(held), hb)
    ref, run = [], None  # (direction, extreme) of the current run
    for xi, ui, ki in zip(xs, up, known, strict=True):
        if not ki:
            run = None
            ref.append(xi)
            continue
        if run is not None and run[0] == ui:
            xi = max(run[1], xi) if ui else min(run[1], xi)
        run = (ui, xi)
        ref.append(run[1])
    assert held == ref


def test_an_edited_walk_rarely_swings_both_legs_forward(walk_capture) -> None:
    """Pipeline level: on the virtual hand's 21 s walk, edited for 20.5 s, the runs of three frames or
    more where both feet move forward relative to the pelvis (faster than 0.3 m/s along its heading),
    which the foot lock turns into a backward recoil, number 4 with the held flex and 13 without it."""
    import mujoco

    from simglove.metrics import runs
    from simglove.pipeline import edit, glove_take

    base, cap = walk_capture
    ed = edit(base, cap.mapping, glove_take("virtual:walk", duration_s=21.0), seconds=20.5)
    q, fps = ed.trajectory.qpos, ed.trajectory.fps
    m = base.humanoid.model
    d = mujoco.MjData(m)
    feet = [m.body(f"{s}_foot").id for s in ("left", "right")]
    rel, fwd = np.empty((q.shape[0], 2, 3)), np.empty((q.shape[0], 3))
    for t in range(q.shape[0]):
        d.qpos[:] = q[t]
        d.qpos[:3] = 0.0
        mujoco.mj_kinematics(m, d)
        rel[t] = d.xpos[feet]
        fwd[t] = d.xmat[m.body("pelvis").id].reshape(3, 3)[:, 0]
    v = np.einsum("tkj,tj->tk", np.diff(rel, axis=0) * fps, fwd[1:])
    both = [(a, b) for a, b in runs((v > 0.3).all(axis=1)) if b - a >= 3]
    assert len(both) <= 6, [(a / fps, b / fps) for a, b in both]
