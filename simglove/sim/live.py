"""Live driving: glove frames → streaming mapper → PD targets → MuJoCo, in real time.

One loop, paced by the glove: each frame is mapped to a pose, the pose's hinge angles become the PD
targets, the root assist (if any) pulls toward the pose's root, and the physics advances by the frame's
interval. Statistics roll as it runs: frame rate, latency from a frame's arrival to the simulated pose
(p50, p99; the mapper's fixed delay is reported beside it), deadline misses (a frame whose processing took
longer than the frame interval), falls (the humanoid is put back on its feet at the mapped pose and the
run goes on) and the assist's share.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from simglove.body.builder import Humanoid
from simglove.glove.source import GloveFrame, GloveSource
from simglove.mapping.model import Mapping
from simglove.mapping.perform import StreamingMapper
from simglove.pipeline import poses_to_qpos
from simglove.sim.assist import ASSIST_ACTUATORS, AssistConfig, RootAssist
from simglove.sim.falls import FallDetector, check_numerics, tilt_from_xmat
from simglove.sim.impact import ImpactSteps

#: Longest frame gap (s) the physics bridges in one go (a stalled glove does not fast-forward time).
MAX_GAP_S = 0.1
#: Frames whose timestamps measure the glove's rate before the mapper starts (~0.25 s at 60 Hz).
RATE_FRAMES = 16


@dataclass
class LiveStats:
    """Rolling figures of a live session."""

    frames: int = 0
    misses: int = 0
    falls: int = 0
    assist_frames: int = 0
    sim_s: float = 0.0
    wall_s: float = 0.0
    latency_s: list[float] = field(default_factory=list)
    mapper_delay_s: float = 0.0
    glove_rate_hz: float = 0.0  # measured from the first frames' timestamps; the mapper's rate

    def summary(self) -> dict[str, float]:
        lat = np.array(self.latency_s[-2000:] or [0.0]) * 1000.0
        return {
            "frames": self.frames,
            "rate_hz": self.frames / self.wall_s if self.wall_s > 0 else 0.0,
            "latency_ms_p50": float(np.percentile(lat, 50)),
            "latency_ms_p99": float(np.percentile(lat, 99)),
            "mapper_delay_ms": self.mapper_delay_s * 1000.0,
            "glove_rate_hz": self.glove_rate_hz,
            "deadline_misses": self.misses,
            "falls": self.falls,
            "assist_share": self.assist_frames / max(self.frames, 1),
            "real_time_factor": self.sim_s / self.wall_s if self.wall_s > 0 else 0.0,
        }

    def line(self) -> str:
        s = self.summary()
        return (f"{s['frames']:6d} frames {s['rate_hz']:5.1f} Hz | latency {s['latency_ms_p50']:.2f}/"
                f"{s['latency_ms_p99']:.2f} ms p50/p99 (+{s['mapper_delay_ms']:.0f} ms mapper delay) | "
                f"misses {s['deadline_misses']} | falls {s['falls']} | "
                f"assist {100 * s['assist_share']:.0f} %")


class LiveSim:
    """The humanoid's physics advanced one glove frame at a time."""

    def __init__(self, humanoid: Humanoid, *, assist: str = "auto") -> None:
        from simglove.sim.physical import physics_model

        self.h = humanoid
        self.cfg = AssistConfig(mode=assist)
        self.m = physics_model(humanoid, self.cfg)
        self.d = mujoco.MjData(self.m)
        self.nh = len(humanoid.hinge_qpos)
        first = self.m.actuator(ASSIST_ACTUATORS[0]).id
        self.assist = RootAssist(self.cfg, float(np.sum(self.m.body_mass)), first)
        self.falls = FallDetector()
        self._torso = self.m.body("torso").id
        self._prev_tilt = 0.0
        self._prev_root: np.ndarray | None = None
        self._root_v = np.zeros(6)  # the mapped root's velocity: linear (world), angular (root frame)
        self._dq = np.zeros(3)
        self._t_target = 0.0  # glove time the physics is to reach (s from the reset)
        # The servo targets as in playback (physical.py): the angle plus the velocity lead (kv/kp)·q̇
        # (here a backward difference: live input has no future), ramped from the last frame's to
        # this one's over the frame by the integrator actuators.
        act = humanoid.actuator_of_hinge
        self._act = act
        self._lead = -self.m.actuator_biasprm[act, 2] / self.m.actuator_gainprm[act, 0]  # kv / kp, s
        self._prev_h: np.ndarray | None = None
        from simglove.sim.reference import foot_geometry

        #: Foot strikes are sub-stepped as in playback (:mod:`simglove.sim.impact`); fine steps so far.
        self.impacts = ImpactSteps(self.m, *foot_geometry(humanoid, self.m))
        self.fine_steps = 0

    def reset(self, pose_qpos: np.ndarray) -> None:
        """Put the humanoid at ``pose_qpos (nq,)`` at rest, its lowest foot point on the floor."""
        from simglove.body.retarget import foot_lowest_z

        q = pose_qpos.copy()
        q[2] -= float(foot_lowest_z(self.h, q[None])[0].min())
        mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[:] = q
        self.d.act[self._act] = q[self.h.hinge_qpos]
        self._prev_h = q[self.h.hinge_qpos].copy()
        mujoco.mj_forward(self.m, self.d)
        self.falls = FallDetector()
        self.impacts.reset()
        self._prev_root = q[:7].copy()
        self._root_v[:] = 0.0
        self._t_target = float(self.d.time)

    def _root_velocity(self, root: np.ndarray, dt: float) -> np.ndarray:
        """The mapped root's velocity from the previous frame's, by finite difference (kept over a
        repeated or zero-length frame)."""
        prev = self._prev_root
        if prev is not None and dt > 1e-4:
            self._root_v[:3] = (root[:3] - prev[:3]) / dt
            mujoco.mju_subQuat(self._dq, root[3:7], prev[3:7])  # in the previous root's frame
            self._root_v[3:] = self._dq / dt
        self._prev_root = root[:7].copy()
        return self._root_v

    def advance(self, pose_qpos: np.ndarray, dt: float) -> bool:
        """Targets from ``pose_qpos``, the pose ``dt`` seconds after the last one; step ``dt`` seconds
        (whole physics steps: the remainder is carried to the next frame, so simulated time keeps up
        with glove time) while the servo targets ramp to it. Returns whether the humanoid fell."""
        m, d = self.m, self.d
        self._t_target += dt
        n = round((self._t_target - float(d.time)) / m.opt.timestep)
        hinges = pose_qpos[self.h.hinge_qpos]  # a new array (fancy indexing)
        lead = self._prev_h is not None and dt > 1e-4
        target = hinges + self._lead * (hinges - self._prev_h) / dt if lead else hinges
        self._prev_h = hinges
        if n > 0:  # from where the last frame's ramp ended to this frame's target, over its steps
            d.ctrl[self._act] = (target - d.act[self._act]) / (n * m.opt.timestep)
        else:
            d.act[self._act] = target
            d.ctrl[self._act] = 0.0
        tilt = tilt_from_xmat(d.xmat[self._torso])
        root_v = self._root_velocity(pose_qpos, dt)
        if self.assist.enabled:
            if self.cfg.mode == "auto":
                risk = self.assist.risk(tilt, (tilt - self._prev_tilt) / max(dt, 1e-3), 0.0,
                                        float(d.qpos[2]), float(d.qvel[2]), float(pose_qpos[2]))
                self.assist.schedule(risk, dt)
            self.assist.apply(m, d, pose_qpos[:7], root_v)
        self._prev_tilt = tilt
        if n > 0:
            self.fine_steps += self.impacts.advance(d, float(d.time), n, split=False)
        check_numerics(d, float(d.time))
        return self.falls.update(float(d.time), float(d.qpos[2]), float(pose_qpos[2]), tilt)


def run_live(
    mapping: Mapping, humanoid: Humanoid, source: GloveSource, *, assist: str = "auto",
    seconds: float | None = None, viewer: bool = False, record: str | None = None,
    report_every_s: float = 2.0, say: Callable[[str], None] = print,
    stop: Callable[[], bool] | None = None,
) -> LiveStats:
    """Drive the humanoid from ``source`` until it ends, ``seconds`` pass, ``stop()`` says so or Ctrl-C
    (the statistics are returned in every case).

    The mapper is built once :data:`RATE_FRAMES` frames have arrived, at their measured rate (its
    smoothing and delay are counted in frames of that rate: a 30 Hz glove mapped as 60 Hz would lag
    and blur twice as long); those frames are then mapped like the rest."""
    nominal = getattr(source, "rate_hz", 60.0) or 60.0
    mapper: StreamingMapper | None = None
    sim = LiveSim(humanoid, assist=assist)
    stats = LiveStats()
    pending: list[GloveFrame] = []
    journal = None
    view = None
    started = False
    last: tuple[float, float] | None = None
    t_wall0 = time.perf_counter()
    last_report = t_wall0
    with source:
        if record:
            from simglove.glove.recorder import JournalWriter, partial_path

            meta = {"rate_hz": getattr(source, "rate_hz", 60.0), "device": getattr(source, "device", "live"),
                    "calibration": np.asarray(source.calibration).tolist(), "source": "simglove live"}
            journal = JournalWriter(partial_path(record), meta)
        if viewer:
            import mujoco.viewer

            view = mujoco.viewer.launch_passive(sim.m, sim.d)
        try:
            while not (stop is not None and stop()):
                if seconds is not None and time.perf_counter() - t_wall0 > seconds:
                    break
                fr = source.read(timeout=0.25)
                if fr is None:
                    if source.ended:
                        break
                    continue
                if journal is not None:
                    journal.append(fr)
                if mapper is None:
                    pending.append(fr)
                    if len(pending) < RATE_FRAMES:
                        continue
                    mapper = _start_mapper(mapping, pending, nominal, stats)
                    todo, pending = pending, []
                else:
                    todo = [fr]
                for f in todo:
                    started, last = _frame(f, mapper, sim, stats, humanoid, started, last)
                if view is not None:
                    if not view.is_running():
                        break
                    view.sync()
                now = time.perf_counter()
                stats.wall_s = now - t_wall0
                if now - last_report >= report_every_s:
                    say(stats.line())
                    last_report = now
            if mapper is None and pending:  # the source ended within the first frames
                mapper = _start_mapper(mapping, pending, nominal, stats)
                for f in pending:
                    started, last = _frame(f, mapper, sim, stats, humanoid, started, last)
        except KeyboardInterrupt:
            say("stopped (Ctrl-C)")
        finally:
            stats.wall_s = time.perf_counter() - t_wall0
            if view is not None:
                view.close()
            if journal is not None:
                from simglove.glove.recorder import recover

                journal.close()
                if journal.n_frames == 0:  # nothing arrived: leave no journal behind to block a rerun
                    journal.path.unlink(missing_ok=True)
                else:
                    recover(journal.path, record)
    return stats


def _start_mapper(mapping: Mapping, first: list[GloveFrame], nominal: float, stats: LiveStats
                  ) -> StreamingMapper:
    """The streaming mapper at the rate ``first``'s timestamps measure (``nominal`` below 2 frames)."""
    from simglove.glove.take import measured_rate

    stats.glove_rate_hz = measured_rate(np.array([f.t for f in first]), nominal)
    mapper = StreamingMapper(mapping, rate_hz=stats.glove_rate_hz)
    stats.mapper_delay_s = mapper.delay_s
    return mapper


def _frame(fr: GloveFrame, mapper: StreamingMapper, sim: LiveSim, stats: LiveStats, humanoid: Humanoid,
           started: bool, last: tuple[float, float] | None) -> tuple[bool, tuple[float, float]]:
    """Map one glove frame and advance the physics to its pose's moment; returns ``(started, last)``,
    ``last`` the frame's arrival time and its pose's moment (s, the glove's clock)."""
    t_in = time.perf_counter()
    pose = mapper.step(fr.t, fr.flex, fr.wrist_pos, fr.tracked)
    q = poses_to_qpos(humanoid, pose[None])[0]
    if not started or last is None:
        sim.reset(q)
        return True, (fr.t, mapper.t_pose)
    # The physics advances by the interval between the poses' own moments (the frames the mapper's
    # delay reaches back to), not between the newest frames: after a gap the two differ.
    dt = min(max(mapper.t_pose - last[1], 0.0), MAX_GAP_S)
    if sim.advance(q, dt):
        stats.falls += 1
        sim.reset(q)
    stats.sim_s += dt
    stats.frames += 1
    stats.assist_frames += sim.assist.weight > 0
    lat = time.perf_counter() - t_in
    stats.latency_s.append(lat)
    if lat > fr.t - last[0] > 0:  # processing outlasted the gap to this frame's arrival
        stats.misses += 1
    return True, (fr.t, mapper.t_pose)
