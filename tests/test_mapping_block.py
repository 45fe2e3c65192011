"""The block path of the streaming mapper: ``step_block`` gives the poses, phase and lift of ``step``
frame by frame and leaves the same state, for any block boundaries and mixed with single steps."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError
from simglove.glove.source import FINGERS
from simglove.glove.take import GloveTake
from simglove.mapping.curves import RescaledCurve
from simglove.mapping.online import DelayedPhase, tracker_frames
from simglove.mapping.perform import POSE_SIZE, StreamingMapper
from simglove.mapping.performance import perform_take
from simglove.motion.gait import builtin_walk
from simglove.pipeline import CAPTURE_SECONDS, capture_stage, glove_take, prepare_base

TOL = 1e-9


@pytest.fixture(scope="module")
def walk(walk_take_capture):
    _, take, cap = walk_take_capture
    return take, cap.mapping


@pytest.fixture(scope="module")
def takes(walk):
    take, _ = walk
    tr = np.ones(take.n_frames, bool)
    tr[:20] = False  # no wrist yet
    tr[300:345] = False  # 0.75 s: coasts, then stops
    tr[600:606] = False
    out = {"mimic-walk": take, "dropouts": replace(take, tracked=tr)}
    for name, seconds in (("hop", 5.0), ("zigzag", 5.0), ("big-strides", 6.0)):
        out[name] = glove_take(f"virtual:{name}", duration_s=seconds)
    return out


def _arrays(take: GloveTake) -> tuple[np.ndarray, ...]:
    return take.t, take.flex, take.wrist_pos, take.tracked


def _per_frame(sm: StreamingMapper, t, flex, wp, tr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    poses, phase, lift = [], [], []
    for k in range(len(t)):
        poses.append(sm.step(float(t[k]), flex[k], wp[k], bool(tr[k])).copy())
        phase.append(sm.phase)
        lift.append(sm.lift)
    return np.array(poses).reshape(-1, POSE_SIZE), np.array(phase), np.array(lift)


def _mixed(sm: StreamingMapper, arrays, edges: list[int], blocks: list[bool]):
    """Frames ``[edges[i], edges[i+1])`` by ``step_block`` where ``blocks[i]``, else by ``step``."""
    out = []
    for a, b, blk in zip(edges[:-1], edges[1:], blocks, strict=True):
        part = [x[a:b] for x in arrays]
        if blk:
            r = sm.step_block(*part)
            out.append((r.poses, r.phase, r.lift))
        else:
            out.append(_per_frame(sm, *part))
    return tuple(np.concatenate(c) for c in zip(*out, strict=True))


def _dp_state(d: DelayedPhase):
    tr = d.tracker
    return copy.deepcopy((d._raw, d._traw, d._sum, d._xs, d._ts, d._k, d._flips, d._dur_new,
                          d.extrema, d._typical, d.x, d.x_new, d.x_held, d._held_rising, d.t, d.direction,
                          d.progress, d.elapsed,
                          d.ready, tr._n, tr._t,
                          tr._ext,
                          tr._start, tr._dur, tr.phase, tr.primed, tr.flipped, tr.n_flips, tr.period,
                          tr.last_tip, tr.last_pit, tr.previous_range))


def _state(sm: StreamingMapper):
    trk = []
    for d in sm._trk:
        trk.append(_dp_state(d))
    root = (sm._xy, sm._heading, sm._wrist, sm._vel, sm._hvel, sm._desk, sm._t_last, sm._lost_since,
            sm.phase, sm.lift, sm._frames, sm.pose.tolist(), list(sm._wq), list(sm._ph))
    live = [(d, type(c).__name__, c.domain) for pr in sm._pairs for d, c in sorted(pr.live.items())]
    switch = [(pr.dir, pr.y, pr.delta, pr.t_sw, pr.inv, pr.c is (pr.live.get(pr.dir) if pr.dir else None))
              for pr in sm._pairs]
    assert sm._dres is not None  # the capture's data residual is exercised too
    d = sm._dres
    dres = (d.hist, d.count, None if d.anchor is None else [a.tolist() for a in d.anchor],
            None if d.last is None else d.last.tolist())
    return copy.deepcopy((trk, root, live, switch, dres))


def _assert_same(a, b) -> None:
    for x, y, what in zip(a, b, ("poses", "phase", "lift"), strict=True):
        assert x.shape == y.shape, what
        assert np.max(np.abs(x - y), initial=0.0) <= TOL, what


@pytest.mark.parametrize("name", ["mimic-walk", "dropouts", "hop", "zigzag", "big-strides"])
def test_blocks_give_the_poses_of_single_steps(walk, takes, name: str) -> None:
    _, mapping = walk
    take = takes[name]
    ref_sm, blk_sm, one_sm = (StreamingMapper(mapping) for _ in range(3))
    ref = _per_frame(ref_sm, *_arrays(take))
    n = take.n_frames
    edges = [*range(0, n, 60), n]
    _assert_same(_mixed(blk_sm, _arrays(take), edges, [True] * (len(edges) - 1)), ref)
    r = one_sm.step_block(*_arrays(take))  # the whole take at once
    _assert_same((r.poses, r.phase, r.lift), ref)
    assert _state(blk_sm) == _state(ref_sm) == _state(one_sm)
    rescaled = any(isinstance(c, RescaledCurve) for pr in ref_sm._pairs for c in pr.live.values())
    assert rescaled == (name in ("hop", "big-strides"))  # Eq. 1 exercised where the range grows
    if name == "dropouts":  # no wrist yet: the root waits; a long dropout: it coasts 0.5 s, then stops
        xy = ref[0][:, :2]
        lag = tracker_frames(take.rate_hz)[1]  # the root reads the wrist of the joints' moment
        assert np.all(xy[:20 + lag] == 0.0) and np.all(np.diff(xy[300 + lag:328 + lag, 0]) != 0.0)
        assert np.all(xy[332 + lag:345 + lag] == xy[332 + lag])


def test_steps_and_blocks_mix(walk) -> None:
    take, mapping = walk
    ref = _per_frame(StreamingMapper(mapping), *_arrays(take))
    sm = StreamingMapper(mapping)
    got = _mixed(sm, _arrays(take), [0, 37, 137, 157, take.n_frames], [False, True, False, True])
    _assert_same(got, ref)


def test_state_after_a_block_is_the_state_after_steps(walk, takes) -> None:
    _, mapping = walk
    take = takes["big-strides"]
    a, b = StreamingMapper(mapping), StreamingMapper(mapping)
    t, flex, wp, tr = _arrays(take)
    _per_frame(a, t[:250], flex[:250], wp[:250], tr[:250])
    b.step_block(t[:250], flex[:250], wp[:250], tr[:250])
    assert _state(a) == _state(b)
    for k in range(250, 300):  # the next steps agree exactly
        assert np.array_equal(a.step(float(t[k]), flex[k], wp[k], bool(tr[k])),
                              b.step(float(t[k]), flex[k], wp[k], bool(tr[k])))
        assert (a.phase, a.lift) == (b.phase, b.lift)


@settings(max_examples=8, deadline=None)
@given(cuts=st.lists(st.integers(0, 360), max_size=12),
       kinds=st.lists(st.booleans(), min_size=13, max_size=13))
def test_any_block_boundaries(walk, takes, cuts: list[int], kinds: list[bool]) -> None:
    _, mapping = walk
    arrays = _arrays(takes["hop"])
    n = len(arrays[0])
    ref = _per_frame(StreamingMapper(mapping), *arrays)
    edges = sorted({0, n, *(c for c in cuts if c < n)})
    got = _mixed(StreamingMapper(mapping), arrays, edges, kinds[:len(edges) - 1])
    _assert_same(got, ref)


def test_times_that_stall_or_go_back(walk) -> None:
    take, mapping = walk
    t, flex, wp, tr = (np.array(a[:400]) for a in _arrays(take))
    t[100:110] = t[100]  # a stalled clock
    t[200:] -= 0.5  # and one that jumps back
    ref = _per_frame(StreamingMapper(mapping), t, flex, wp, tr)
    got = _mixed(StreamingMapper(mapping), (t, flex, wp, tr), [0, 150, 205, 400], [True, True, True])
    _assert_same(got, ref)


@pytest.mark.parametrize("window, delay", [(7, 8), (1, 0), (5, 2), (3, 9)])
def test_delayed_phase_blocks(window: int, delay: int) -> None:
    rng = np.random.default_rng(window * 10 + delay)
    t = np.arange(500) / 60.0
    x = np.round((0.4 + 0.15 * np.sin(2 * np.pi * t) + rng.normal(0, 0.01, t.size)) * 63) / 63
    a, b = DelayedPhase(window=window, delay=delay), DelayedPhase(window=window, delay=delay)
    ref = []
    states = []
    for k in range(t.size):
        a.push(float(x[k]), float(t[k]))
        ref.append((a.x, a.t, a.direction == "rising", a.progress, a.elapsed, a.typical_range(), a.x_new,
                    a.x_held))
        states.append(_dp_state(a) if a.tracker.flipped or k % 37 == 0 else None)
    # Blocks that end on every frame that flipped, and on a few others.
    ends = sorted({k + 1 for k, s in enumerate(states) if s is not None} | {1, 4, 500})
    got = []
    for lo, hi in zip([0, *ends[:-1]], ends, strict=True):
        pb = b.push_block(x[lo:hi], t[lo:hi])
        ranges = [rg for a0, b0, _, rg in pb.runs for _ in range(a0, b0)]
        got += list(zip(pb.x, pb.t, pb.rising, pb.progress, pb.elapsed, ranges, pb.x_new, pb.x_held,
                        strict=True))
        if states[hi - 1] is not None:
            assert _dp_state(b) == states[hi - 1], hi
    assert got == ref
    assert _dp_state(b) == _dp_state(a)


def test_a_twitch_does_not_shorten_the_next_half_cycle() -> None:
    # A 1 Hz finger (half-cycles of 0.5 s) with a 4-frame twitch in the rising half-cycle around t = 2 s:
    # the tracker sees a short tip-pit pair there. The falling half-cycle after it (t = 2.25-2.75 s) must
    # be timed by the earlier falling half-cycles (0.5 s), not by the twitch's 0.03-0.07 s, which made
    # ``elapsed`` hit its 1.5 stop a few frames in (and the phase residual popped the knees).
    t = np.arange(165) / 60.0
    x = 0.4 + 0.15 * np.sin(2 * np.pi * t)
    x[(t >= 1.97) & (t < 2.05)] -= 0.25
    x = np.round(x * 63) / 63
    for path in ("push", "block"):
        d = DelayedPhase()
        got = []
        if path == "block":
            pb = d.push_block(x, t)
            got = list(zip(pb.t, pb.elapsed, pb.rising, strict=True))
        else:
            for k in range(t.size):
                d.push(float(x[k]), float(t[k]))
                got.append((d.t, d.elapsed, d.direction == "rising"))
        flips = [a for a, _ in d._flips]
        assert any(1.9 < a < 2.1 for a in flips), flips  # the twitch was seen
        fall = [(tt, e) for tt, e, up in got if 2.35 <= tt <= 2.65 and not up]
        assert len(fall) > 10
        for tt, e in fall:
            assert abs(e - (tt - 2.25) / 0.5) < 0.2, (path, tt, e)


def test_an_empty_block_is_a_no_op_and_bad_shapes_say_so(walk) -> None:
    take, mapping = walk
    sm = StreamingMapper(mapping)
    t, flex, wp, tr = _arrays(take)
    sm.step_block(t[:30], flex[:30], wp[:30], tr[:30])
    before = _state(sm)
    r = sm.step_block(t[:0], flex[:0], wp[:0], tr[:0])
    assert r.poses.shape == (0, POSE_SIZE) and r.phase.shape == r.lift.shape == (0,)
    assert _state(sm) == before
    with pytest.raises(MappingError, match=r"flex must have shape \(10, 5\)"):
        sm.step_block(t[:10], flex[:10, :4], wp[:10], tr[:10])
    with pytest.raises(MappingError, match="wrist_pos must have shape"):
        sm.step_block(t[:10], flex[:10], wp[:9], tr[:10])
    with pytest.raises(MappingError, match="tracked must have shape"):
        sm.step_block(t[:10], flex[:10], wp[:10], tr[:10, None])
    with pytest.raises(MappingError, match=r"t must have shape \(N,\)"):
        sm.step_block(t[:10, None], flex[:10], wp[:10], tr[:10])
    assert _state(sm) == before


def test_non_finite_input_names_the_frame_and_changes_nothing(walk) -> None:
    take, mapping = walk
    t, flex, wp, tr = (np.array(a[:100]) for a in _arrays(take))
    col = ["thumb", "index", "middle", "ring", "pinky"].index(mapping.topology.fingers[0])
    bad = flex.copy()
    bad[70, col] = math.nan
    ref, sm = StreamingMapper(mapping), StreamingMapper(mapping)
    ref.step_block(t[:50], flex[:50], wp[:50], tr[:50])
    sm.step_block(t[:50], flex[:50], wp[:50], tr[:50])
    with pytest.raises(MappingError, match=r"frame 70 \(t = .*\) is not finite"):
        sm.step_block(t[50:], bad[50:], wp[50:], tr[50:])
    assert _state(sm) == _state(ref)
    for k in range(50, 70):
        sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
    with pytest.raises(MappingError, match="frame 70 "):
        sm.step(float(t[70]), bad[70], wp[70], bool(tr[70]))
    with pytest.raises(MappingError, match="frame 70 "):
        sm.step(math.inf, flex[70], wp[70], bool(tr[70]))
    ref.step_block(t[50:70], flex[50:70], wp[50:70], tr[50:70])
    assert _state(sm) == _state(ref)
    unmapped = next(c for c in range(5) if c not in sm._col)
    odd = flex[70:].copy()
    odd[:, unmapped] = math.nan  # a finger the mapping does not use is not read
    sm.step_block(t[70:], odd, wp[70:], tr[70:])


def test_perform_take_in_blocks_or_frame_by_frame(walk, takes) -> None:
    _, mapping = walk
    take = takes["zigzag"]
    a = perform_take(mapping, take)
    b = perform_take(mapping, take, block=None)
    c = perform_take(mapping, take, block=1000, seconds=3.0)
    for x, y in ((a.poses, b.poses), (a.phase, b.phase), (a.lift, b.lift)):
        assert np.max(np.abs(x - y)) <= TOL
    assert np.array_equal(a.t, b.t) and c.poses.shape[0] == c.t.size < take.n_frames
    assert np.max(np.abs(c.poses - b.poses[:c.t.size])) <= TOL
    # Block latencies are each block's time shared by its frames: equal within a block.
    assert np.all(a.latency_s > 0) and np.all(a.latency_s[:60] == a.latency_s[0])
    for bad in (0, -3, 2.5, True):
        with pytest.raises(MappingError, match="block must be"):
            perform_take(mapping, take, block=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("strip", ["all", "half"])
def test_blocks_match_steps_with_and_without_phase_residuals(walk, takes, strip: str) -> None:
    """Mappings from before the residuals (none), and some pairs with and some without (the block path
    must add and clamp exactly where ``step`` does) -- with curve limits wider than the joint's range, so
    a clamp applied where it should not be would show."""
    _, mapping = walk
    curves = {}
    for i, (key, cs) in enumerate(sorted(mapping.curves.items())):
        keep = strip == "half" and i % 2 == 0
        # shifted up 3 rad, limits opened: the curves now leave the joint's range (a hand-made file)
        curves[key] = {d: replace(c if keep else c.with_phase_residual([]), coefficients=c.coefficients + 3.0,
                                  limits=(c.limits[0] - 4.0, c.limits[1] + 4.0)) for d, c in cs.items()}
    m2 = replace(mapping, curves=curves)
    assert any(c.phase_residual.size for cs in curves.values() for c in cs.values()) == (strip == "half")
    take = takes["big-strides"]
    ref = _per_frame(StreamingMapper(m2), *_arrays(take))
    r = StreamingMapper(m2).step_block(*_arrays(take))
    _assert_same((r.poses, r.phase, r.lift), ref)


@pytest.mark.parametrize("pairs", [(("index", "left_hip_flex"), ("index", "left_knee")),
                                   (("middle", "right_knee"),)])
def test_one_finger_topologies_agree_exactly(pairs) -> None:
    """One finger (and one joint): the data residual's sums over a single finger's neighbours must
    not round differently in a one-frame block (NumPy pairs up the terms of a short contiguous axis)."""
    from simglove.mapping.topology import Topology

    base = prepare_base(builtin_walk(duration=CAPTURE_SECONDS))
    take = glove_take("virtual:mimic-walk", base=base)
    mapping = capture_stage(base, take, topology=Topology(pairs)).mapping
    assert mapping.data_residual is not None and len(mapping.data_residual.fingers) == 1
    arrays = tuple(x[:600] for x in _arrays(take))
    ref = _per_frame(StreamingMapper(mapping), *arrays)
    whole = StreamingMapper(mapping).step_block(*arrays)
    np.testing.assert_array_equal(whole.poses[:, 7:], ref[0][:, 7:])
    mixed = _mixed(StreamingMapper(mapping), arrays, [0, 1, 2, 97, 98, 350, 600], [True, False, True, False,
                                                                                True, False])
    np.testing.assert_array_equal(mixed[0][:, 7:], ref[0][:, 7:])


def test_data_residual_follows_at_the_capture_rate(walk) -> None:
    """Performed at half the capture's rate, the rows followed between searches move on two captured
    frames per performed frame (the capture's rate is in the mapping)."""
    from simglove.mapping.residual_lookup import ResidualLookup

    mapping = walk[1]
    dr = mapping.data_residual
    assert dr.rate_hz == pytest.approx(60.0)
    fingers = list(mapping.topology.fingers)
    at60 = ResidualLookup(dr, fingers, mapping.finger_domains, 60.0, 5).t
    at30 = ResidualLookup(dr, fingers, mapping.finger_domains, 30.0, 2).t
    np.testing.assert_array_equal(at30.ahead[1], at60.ahead[2])
    np.testing.assert_array_equal(at30.ahead[2], at60.ahead[1][at60.ahead[3]])


@pytest.mark.parametrize("block", [False, True])
def test_the_root_reads_the_wrist_of_the_joints_moment(walk, block: bool) -> None:
    """The joints are the pose of ``delay`` frames back (the trackers' delay); the root must be of the
    same moment, or a hop's lift comes 133 ms before the legs' push-off. A wrist that rises by 5 cm at
    frame ``j`` lifts the body from frame ``j + delay`` on, by the same amount (minus the dead band;
    the desk level then creeps up) whichever path maps it, and a wrist that travels moves the root
    ``delay`` frames late."""
    take, mapping = walk
    lag = tracker_frames(take.rate_hz)[1]
    assert lag == 8  # 133 ms at 60 Hz
    t, flex, wp, tr = (np.array(a[:300]) for a in _arrays(take))
    wp = np.repeat(wp[:1], 300, axis=0)  # a still wrist...
    j = 150
    wp[j:, 2] += 0.05  # ...that rises at frame j
    wp[200:, 0] += 0.01 * np.arange(100)  # and travels from frame 200
    sm = StreamingMapper(mapping)
    if block:
        out = sm.step_block(t[:97], flex[:97], wp[:97], tr[:97])  # a block edge inside nothing special
        rest = sm.step_block(t[97:], flex[97:], wp[97:], tr[97:])
        lift = np.concatenate([out.lift, rest.lift])
        x = np.concatenate([out.poses[:, 0], rest.poses[:, 0]])
    else:
        poses, _, lift = _per_frame(sm, t, flex, wp, tr)
        x = poses[:, 0]
    want = mapping.root.lift_scale * max(0.0, 0.05 - mapping.root.lift_deadband)
    assert want > 0.0
    assert np.all(lift[:j + lag] == 0.0)
    assert 0.9 * want < lift[j + lag] <= want  # the desk level creeps up after the rise (slowly)
    assert np.all(x[:200 + lag + 1] == x[0])  # the root starts to travel with the delayed wrist
    assert x[200 + lag + 2] != x[0]


def test_pose_times_are_the_moments_the_delay_reaches_back_to(walk) -> None:
    """On a take with a 0.25 s gap (a glove reconnecting), the pose of frame k is of frame k - delay, so
    its time is that frame's time, not frame k's time minus the nominal delay (which would date the
    eight poses after the gap 0.25 s late); the same in blocks and frame by frame, and the root and the
    joints stay of one moment."""
    take, mapping = walk
    lag = tracker_frames(take.rate_hz)[1]
    n = 400
    t = np.array(take.t[:n], dtype=np.float64)
    t[240:] += 0.25  # the gap
    gapped = replace(take, t=t, **{f: getattr(take, f)[:n] for f in
                                   ("flex", "flex_raw", "wrist_pos", "wrist_quat", "tracked", "buttons")})
    for block in (None, 240, 97):
        perf = perform_take(mapping, gapped, block=block)
        want = np.concatenate([t[:lag] - t[0] - lag / take.rate_hz, t[:n - lag] - t[0]])
        assert np.array_equal(perf.t, want), block
    sm = StreamingMapper(mapping)
    for k in range(250):
        sm.step(float(t[k]), take.flex[k], take.wrist_pos[k], bool(take.tracked[k]))
    assert sm.t_pose == t[249 - lag] == sm._trk[0].t
    assert sm._t_last == t[249 - lag]  # the root's last wrist sample is of the same moment


def test_the_heading_turns_at_a_bounded_rate_and_never_jumps(walk) -> None:
    """A body at rest facing +x whose wrist sets off along +y turns toward +y at no more than
    MAX_HEADING_RATE (it snapped round in one frame before), and a wrist going round in circles turns
    the body continuously: no frame-to-frame jump of the heading (by 2π at ±π) nor a sign flip of
    the pose's quaternion, which would break interpolating the poses."""
    from simglove.mapping.perform import MAX_HEADING_RATE

    take, mapping = walk
    n = 600
    t, flex, tr = np.array(take.t[:n]), np.array(take.flex[:n]), np.ones(n, bool)
    speed = 2.0 * mapping.root.wrist_speed  # well above the heading's speed gate
    wp = np.zeros((n, 3))
    wp[:, 1] = speed * (t - t[0])  # straight along +y
    sm = StreamingMapper(mapping)
    heading = []
    for k in range(n):
        sm.step(float(t[k]), flex[k], wp[k], bool(tr[k]))
        heading.append(sm._heading)
    h = np.array(heading)
    assert np.max(np.abs(np.diff(h))) <= MAX_HEADING_RATE / take.rate_hz + 1e-12
    want = math.pi / 2 + mapping.root.heading_offset
    assert abs((h[-1] - want + math.pi) % (2 * math.pi) - math.pi) < 0.05  # it got there
    r, w = 0.3, 2 * math.pi / 3.0  # a 0.3 m circle every 3 s: four laps in 10 s
    m2 = 600
    tt = np.arange(m2) / take.rate_hz
    circle = np.stack([r * np.sin(w * tt), r * (1 - np.cos(w * tt)), np.zeros(m2)], axis=1)
    reps = int(np.ceil(m2 / take.n_frames))
    fl = np.concatenate([take.flex] * reps)[:m2]
    for path in ("step", "block"):
        sm = StreamingMapper(mapping)
        if path == "step":
            poses = np.array([sm.step(float(tt[k]), fl[k], circle[k], True).copy() for k in range(m2)])
        else:
            poses = sm.step_block(tt, fl, circle, np.ones(m2, bool)).poses
        q = poses[120:, 3:7]
        assert np.min(np.sum(q[1:] * q[:-1], axis=1)) > 0.9, path  # no flip, no jump


def test_a_rescaled_curve_takes_over_without_a_jump(walk) -> None:
    # The index finger's excursion grows 1.7-fold from 8 s on: Eq. (1) starts rescaling its curves when
    # the typical range leaves the captured one, which happens inside a half-cycle. The new curve takes
    # over through the switch offset, as at a direction switch; it used to replace the old one outright
    # (a review measured a 28° hip step in the big strides).
    take, mapping = walk
    flex = np.array(take.flex)
    i = FINGERS.index("index")
    late = take.t >= 8.0
    mid = float(np.mean(flex[:, i]))
    flex[late, i] = np.clip(mid + 1.7 * (flex[late, i] - mid), 0.0, 1.0)
    big = replace(take, flex=flex)
    sm_a, sm_b = StreamingMapper(mapping), StreamingMapper(mapping)
    t, fx, wp, tr = _arrays(big)
    pairs = [p for p in sm_a._pairs if JOINT_NAMES[p.hinge] in ("left_hip_flex", "left_knee")]
    rows, used = [], []
    for k in range(len(t)):
        rows.append(sm_a.step(float(t[k]), fx[k], wp[k], bool(tr[k])).copy())
        dirs = [sm_a._trk[p.finger].direction for p in pairs]
        used.append([(d, p.live[d]) for d, p in zip(dirs, pairs, strict=True)])  # the curve of the frame
    a = np.array(rows)
    np.testing.assert_allclose(sm_b.step_block(t, fx, wp, tr).poses, a, rtol=0, atol=1e-9)
    takeovers = 0
    for j, p in enumerate(pairs):
        col = 7 + p.hinge
        for k in range(1, len(t)):
            (d0, c0), (d1, c1) = used[k - 1][j], used[k][j]
            if d0 == d1 and c0 is not c1:  # a new curve in the same direction
                takeovers += 1
                assert abs(np.degrees(a[k, col] - a[k - 1, col])) < 10.0, (JOINT_NAMES[p.hinge], k)
    assert takeovers >= 2  # Eq. (1) did act, inside half-cycles


def testblend_phases_hand_computed() -> None:
    from simglove.mapping.blend import PHASE_SHED_RATE, SWITCH_BLEND_S, blend_phases

    t = (np.arange(40) / 60.0).tolist()
    ramp = [(0.9 + k / 60.0) % 1.0 for k in range(40)]  # 1 cycle/s through the wrap at 1: no jump
    st = [math.nan, 0.0, 0.0, 0.0, 0.0, 1.0 / SWITCH_BLEND_S]
    assert blend_phases(st, ramp, t) == ramp  # bit for bit
    # A jump of +0.3 cycles at frame 20: held there, then the offset decays quadratically over
    # 0.3 / PHASE_SHED_RATE s (longer than SWITCH_BLEND_S), and the output is the raw phase again after.
    raw = [(0.2 + k / 60.0 + (0.3 if k >= 20 else 0.0)) % 1.0 for k in range(40)]
    st = [math.nan, 0.0, 0.0, 0.0, 0.0, 1.0 / SWITCH_BLEND_S]
    out = blend_phases(st, raw, t)
    assert out[:20] == raw[:20]
    assert out[20] == pytest.approx(out[19], abs=1e-12)  # the last output held
    off = -(0.3 + 1.0 / 60.0)  # from the last output to the new raw phase
    dur = abs(off) / PHASE_SHED_RATE
    for k in range(21, 40):
        om = max(0.0, 1.0 - (t[k] - t[20]) / dur)
        assert (out[k] - (raw[k] + off * om * om) + 0.5) % 1.0 - 0.5 == pytest.approx(0.0, abs=1e-12)
    # 1/60 of motion plus the quadratic shedding at most twice PHASE_SHED_RATE (1/30 of a cycle a frame).
    assert max((np.diff(out) + 0.5) % 1.0 - 0.5) < 1 / 60 + 2 * PHASE_SHED_RATE / 60 + 1e-9
    # The state carries over: a second call continues the decay where the first stopped.
    st = [math.nan, 0.0, 0.0, 0.0, 0.0, 1.0 / SWITCH_BLEND_S]
    assert blend_phases(st, raw[:25], t[:25]) + blend_phases(st, raw[25:], t[25:]) == out


def test_the_base_cycle_phase_does_not_jump(walk) -> None:
    # Big strides end many of the lead finger's half-cycles early, and the raw phase jumped by up to 0.4
    # cycles in one frame there (the toes by 31°, the pelvis height by 3 cm).
    perf = perform_take(walk[1], glove_take("virtual:big-strides", duration_s=12.0))
    step = np.abs((np.diff(perf.phase) + 0.5) % 1.0 - 0.5)
    assert step.max() < 0.1, step.max()  # a 3 cycles/s step plus an offset's shed (0.38 before)


def test_duration_stays_positive_on_a_clock_that_stalls_or_steps_back() -> None:
    from simglove.mapping.online import _duration

    # Kept flips at equal or decreasing times (a review's case: the mapper divided by zero there).
    assert _duration([1.05, 1.05, 1.1, 1.0667, 0.9833], [True, False, True, False, True], -0.015) == 0.5
    assert _duration([1.0, 1.0, 1.0, 1.0], [True, False, True, False], 0.3) == 0.3
    # A threefold rise in tempo is not a row of twitches: the two last falling half-cycles, averaged.
    assert _duration([0.0, 0.9, 1.8, 2.7, 2.95, 3.2], [True, False, True, False, True, False], 0.45) == (
        pytest.approx(0.5 * (0.9 + 0.25)))


def testblend_phases_holds_the_offset_when_the_clock_steps_back() -> None:
    from simglove.mapping.blend import SWITCH_BLEND_S, blend_phases

    t = [k / 60.0 for k in range(30)]
    t[20:] = [x - 0.5 for x in t[20:]]  # the clock steps back 0.5 s at frame 20
    raw = [(0.2 + k / 60.0 + (0.3 if k >= 15 else 0.0)) % 1.0 for k in range(30)]
    st = [math.nan, 0.0, 0.0, 0.0, 0.0, 1.0 / SWITCH_BLEND_S]
    out = blend_phases(st, raw, t)
    off = [(o - r + 0.5) % 1.0 - 0.5 for o, r in zip(out, raw, strict=True)]
    assert max(abs(x) for x in off) <= 0.3 + 1.0 / 60.0 + 1e-12  # never beyond the jump it took over
