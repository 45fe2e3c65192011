"""Live driving, headless: the virtual glove paced in real time, and a UDP stream on loopback."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from simglove.errors import GloveError
from simglove.glove.live import LiveSource
from simglove.glove.source import GloveFrame, SourceStatus
from simglove.glove.take import load_take
from simglove.glove.udp import UdpSource, send_frame
from simglove.hand import VirtualSource, synthesize_take
from simglove.sim.live import run_live


@pytest.fixture(scope="module")
def mapped(walk_capture):
    base, cap = walk_capture
    return base, cap.mapping


def test_live_virtual_glove_in_real_time(mapped, tmp_path) -> None:
    base, mapping = mapped
    out = tmp_path / "live.npz"
    src = VirtualSource("walk", realtime=True, duration_s=3.0)
    lines: list[str] = []
    stats = run_live(mapping, base.humanoid, src, record=str(out), say=lines.append, report_every_s=1.0)
    s = stats.summary()
    assert s["frames"] >= 170  # 3 s at 60 Hz, the first frame only places the body
    assert stats.sim_s == pytest.approx(3.0, abs=0.1)
    assert s["real_time_factor"] == pytest.approx(1.0, abs=0.25)  # paced by the glove, not faster
    assert s["latency_ms_p99"] < 50.0 and s["deadline_misses"] <= 0.05 * s["frames"]
    assert s["mapper_delay_ms"] == pytest.approx(133.3, abs=1.0)
    assert lines and "latency" in lines[0]
    take = load_take(out)
    assert take.n_frames == s["frames"] + 1


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_live_udp_stream(mapped) -> None:
    base, mapping = mapped
    take = synthesize_take("walk", duration_s=2.5).take
    port = _free_port()
    finished: list[float] = []

    def sender() -> None:
        time.sleep(0.3)  # let the live loop open its socket
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.monotonic()
        for k in range(take.n_frames):
            wait = t0 + float(take.t[k]) - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            send_frame(sock, ("127.0.0.1", port), float(take.t[k]), take.flex[k].tolist(),
                       take.wrist_pos[k].tolist(), take.wrist_quat[k].tolist())
        sock.close()
        finished.append(time.monotonic())

    th = threading.Thread(target=sender, daemon=True)
    th.start()
    stats = run_live(mapping, base.humanoid, UdpSource(port), seconds=8.0, say=lambda _: None,
                     stop=lambda: bool(finished) and time.monotonic() > finished[0] + 0.5)
    th.join(timeout=5)
    s = stats.summary()
    assert s["frames"] >= 0.9 * take.n_frames
    assert stats.sim_s == pytest.approx(take.duration, abs=0.2)
    assert s["latency_ms_p99"] < 50.0


def test_live_physics_sub_steps_foot_strikes() -> None:
    """The live loop steps one glove frame at a time and sub-steps strikes as playback does: a probe
    run fed frame by frame takes fine steps, and the same time passes: the glove's, to within a physics
    step, also where a frame is not a whole number of steps (the remainder carries over)."""
    from simglove.body import retarget_motion
    from simglove.motion.probes import load_any
    from simglove.sim.live import LiveSim

    h, ref = retarget_motion(load_any("probe:run?duration=3"))
    sim = LiveSim(h, assist="full")
    sim.reset(ref.qpos[0])
    for q in ref.qpos[1:]:
        sim.advance(q, 1.0 / ref.fps)
    assert sim.fine_steps > 0
    assert float(sim.d.time) == pytest.approx((ref.n_frames - 1) / ref.fps, abs=sim.m.opt.timestep / 2)
    assert np.isfinite(sim.d.qpos).all() and sim.d.qpos[2] > 0.6  # still up (the assist is full)


def test_live_measures_the_glove_rate_and_ctrl_c_keeps_the_statistics(mapped, tmp_path) -> None:
    """A 30 Hz take replayed by a source that claims 60 Hz: the mapper is built at the measured 30 Hz
    (its delay is then 4 frames, the same 133 ms); Ctrl-C mid-way still returns the statistics and
    the take."""
    from dataclasses import replace

    from simglove.glove.file import FileSource
    from simglove.glove.take import ARRAY_KEYS

    base, mapping = mapped
    tk = synthesize_take("walk", duration_s=4.0).take
    keep = np.arange(0, tk.n_frames, 2)
    tk30 = replace(tk, rate_hz=30.0, **{k: getattr(tk, k)[keep] for k, _, _ in ARRAY_KEYS})

    class Interrupted(FileSource):
        def read(self, timeout=None):
            if self._i >= 90:
                raise KeyboardInterrupt
            return super().read(timeout)

    src = Interrupted(tk30)
    src.rate_hz = 60.0
    lines: list[str] = []
    out = tmp_path / "live.npz"
    stats = run_live(mapping, base.humanoid, src, record=str(out), say=lines.append)
    assert stats.summary()["glove_rate_hz"] == pytest.approx(30.0, rel=1e-6)
    assert stats.summary()["mapper_delay_ms"] == pytest.approx(133.3, abs=1.0)
    assert stats.frames == 89 and any("stopped" in ln for ln in lines)
    assert load_take(out).n_frames == 90


def test_live_record_with_no_frames_leaves_nothing_behind(mapped, tmp_path) -> None:
    base, mapping = mapped
    out = tmp_path / "none.npz"
    for _ in range(2):  # a second run to the same path is not blocked by a stale journal
        stats = run_live(mapping, base.humanoid, UdpSource(_free_port()), seconds=0.3, record=str(out),
                         say=lambda _: None)
        assert stats.frames == 0
    assert list(tmp_path.iterdir()) == []


def test_live_assist_tracks_the_mapped_root_speed(mapped) -> None:
    """The live assist damps toward the mapped root's velocity, not toward rest: with the assist on all
    the time the body keeps up with the mapped course (it lagged metres behind when damped to rest)."""
    from simglove.mapping.perform import StreamingMapper
    from simglove.pipeline import poses_to_qpos
    from simglove.sim.live import LiveSim

    base, mapping = mapped
    tk = synthesize_take("walk", duration_s=6.0).take
    mapper = StreamingMapper(mapping, rate_hz=tk.rate_hz)
    sim = LiveSim(base.humanoid, assist="full")
    q = None
    for k in range(tk.n_frames):
        pose = mapper.step(float(tk.t[k]), tk.flex[k], tk.wrist_pos[k], bool(tk.tracked[k]))
        q = poses_to_qpos(base.humanoid, pose[None])[0]
        if k == 0:
            sim.reset(q)
        else:
            sim.advance(q, float(tk.t[k] - tk.t[k - 1]))
    assert sim.d.time == pytest.approx(tk.duration, abs=0.003)
    assert np.linalg.norm(sim.d.qpos[:2] - q[:2]) < 1.0


def test_live_targets_lead_like_playback_and_ramp_over_the_frame(mapped) -> None:
    """A live frame's servo targets are built as playback's: the angle plus the velocity lead (kv/kp)·q̇
    (a backward difference), reached at the end of the frame by the integrator's ramp from the last
    frame's target (held over the frame before, the target came half a frame early and without the
    lead the knees lagged ~30 ms more than in playback)."""
    from simglove.canonical import JOINT_NAMES
    from simglove.sim.live import LiveSim

    base, _ = mapped
    h = base.humanoid
    sim = LiveSim(h, assist="off")
    q0 = h.model.qpos0.copy()
    sim.reset(q0)
    knee = JOINT_NAMES.index("left_knee")
    a = int(h.actuator_of_hinge[knee])
    kp, kv = sim.m.actuator_gainprm[a, 0], -sim.m.actuator_biasprm[a, 2]
    start = float(sim.d.act[a])
    q1 = sim.d.qpos.copy()  # the reset pose (feet on the floor), the left knee bent 0.06 rad more
    q1[h.hinge_qpos[knee]] += 0.06
    sim.advance(q1, 1.0 / 60.0)
    want = q1[h.hinge_qpos[knee]] + (kv / kp) * 0.06 * 60.0
    assert float(sim.d.act[a]) == pytest.approx(want, abs=1e-9)  # reached at the frame's end
    ramp_s = round(1.0 / 60.0 / sim.m.opt.timestep) * sim.m.opt.timestep  # the frame's whole steps
    assert float(sim.d.ctrl[a]) == pytest.approx((want - start) / ramp_s, rel=1e-6)  # by a ramp


def test_live_physics_advances_by_the_poses_moments_across_a_gap(mapped) -> None:
    """After a 0.05 s gap in the glove stream the physics advances by the interval between the poses'
    own moments (the frames the mapper's delay reaches back to), so it crosses the gap when the
    delayed moment does, 8 frames later, not at the newest frame."""
    from simglove.glove.source import GloveFrame
    from simglove.mapping.perform import StreamingMapper
    from simglove.sim.live import LiveSim, LiveStats, _frame

    base, mapping = mapped
    tk = synthesize_take("walk", duration_s=3.0).take
    t = tk.t - tk.t[0]
    t[100:] += 0.05
    mapper = StreamingMapper(mapping, rate_hz=tk.rate_hz)
    # Held up (assist full): a fall restarts the simulation and its clock, which is not what this
    # test is about (with the assist off the body fell and restarted here, once at the very frame
    # that crosses the gap).
    sim, stats = LiveSim(base.humanoid, assist="full"), LiveStats()
    started, last = False, None
    steps = []
    for k in range(140):
        fr = GloveFrame(t=float(t[k]), flex=tk.flex[k], wrist_pos=tk.wrist_pos[k],
                        wrist_quat=tk.wrist_quat[k], tracked=bool(tk.tracked[k]), buttons=0,
                        flex_raw=tk.flex_raw[k])
        d0 = sim.d.time
        started, last = _frame(fr, mapper, sim, stats, base.humanoid, started, last)
        steps.append(sim.d.time - d0)
    lag = mapper._wdelay
    assert min(steps) >= 0.0  # no restart
    big = [k for k, s in enumerate(steps) if s > 0.04]
    assert big == [100 + lag]



class Counter(LiveSource):
    """A LiveSource whose device counts up, one frame per ``_produce``, silent on scripted calls."""

    def __init__(self, silent: set[int], **kw) -> None:
        super().__init__(**kw)
        self.device = "counter"
        self.silent = silent
        self.calls: list[tuple[str, str]] = []
        self.k = 0

    def _begin_session(self) -> None:
        self.k = 0

    def _connect(self) -> None:
        self.calls.append(("connect", threading.current_thread().name))

    def _disconnect(self) -> None:
        self.calls.append(("disconnect", threading.current_thread().name))

    def _produce(self) -> GloveFrame | None:
        time.sleep(0.005)
        self.k += 1
        if self.k in self.silent:
            return None
        return GloveFrame(self._now(), np.full(5, self.k % 1000), np.zeros(5), np.zeros(3),
                          np.array([1.0, 0, 0, 0]), False, 0)


def test_live_source_reader_owns_the_device_reports_stalls_and_reopens() -> None:
    """The generic reader: only the reader thread disconnects; a silence of stall_s is reported once
    and cleared by the next frame; a closed source opens again as a new session."""
    events: list[SourceStatus] = []
    src = Counter(set(range(5, 120)), stall_s=0.2, on_status=events.append)
    with src:
        got: list[int] = []
        end = time.monotonic() + 3.0
        while time.monotonic() < end and len(got) < 10:
            f = src.read(timeout=0.1)
            if f is not None:
                got.append(int(f.flex_raw[0]))
    assert got == [1, 2, 3, 4, *range(120, 126)]
    assert [e.kind for e in events] == ["stalled", "resumed"] and "0.2 s" in events[0].message
    assert src.calls[0] == ("connect", "MainThread")
    assert src.calls[-1] == ("disconnect", "Counter-reader")  # the reader closed its own device
    assert src.calls.count(("disconnect", "Counter-reader")) == 1
    while src.read(timeout=0.0) is not None:  # frames queued before close stay readable
        pass
    assert src.ended
    with src:  # a new session: not ended, time from 0, counting again, no old frames or events
        assert not src.ended and src.status_log == []
        f = src.read(timeout=1.0)
        assert f is not None and int(f.flex_raw[0]) == 1 and f.t < 0.05
    with pytest.raises(GloveError, match="stall_s"):
        Counter(set(), stall_s=-1.0)
