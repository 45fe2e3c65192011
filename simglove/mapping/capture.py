"""The capture stage (paper Sec. 3.2 and 4): from a base motion and the hand mimicking it, a :class:`Mapping`.

For each finger of the topology: smooth its bend and its leg's hip flexion (average filter, then a
truncated Fourier series), find tips and pits, match them (a piecewise time warp), then for every joint
that finger drives pool the (finger, joint) sample pairs of all rising half-cycles and all falling
half-cycles and fit one B-spline curve to each. The base motion's averaged cycle keeps the degrees of
freedom the glove does not drive; the wrist's travel against the body's gives the root scale.
"""

from __future__ import annotations

import datetime as _dt
import itertools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.canonical import JOINT_NAMES, joint
from simglove.errors import MappingError
from simglove.glove.source import FINGERS
from simglove.glove.take import GloveTake
from simglove.mapping.curves import MappingCurve, fit_mapping_curve
from simglove.mapping.data_residual import learn_data_residual
from simglove.mapping.extrema import find_extrema
from simglove.mapping.model import BaseCycle, Mapping, RootScale
from simglove.mapping.online import SMOOTH_FRAMES, tracker_frames
from simglove.mapping.perform import DESK_TAU_S, LIFT_DEADBAND_M
from simglove.mapping.residual import RESIDUAL_BINS, phase_residuals  # noqa: F401 (RESIDUAL_BINS re-exported)
from simglove.mapping.signal import SmoothingSettings, SmoothResult, smooth_signal
from simglove.mapping.sync import SyncResult, sync_extrema
from simglove.mapping.topology import Topology
from simglove.motion.rotations import axis_angle_quat, quat_mul

F = NDArray[np.float64]
BASE_CYCLE_SAMPLES = 64
_HINGE = {n: i for i, n in enumerate(JOINT_NAMES)}


@dataclass(frozen=True, eq=False)
class BaseSignals:
    """The base motion as the capture stage sees it (canonical humanoid coordinates).

    Attributes:
        t: ``(T,)`` frame times, s.
        hinges: ``(T, 28)`` canonical hinge angles, rad, :data:`JOINT_NAMES` order.
        root_pos: ``(T, 3)`` pelvis position, m; root_quat: ``(T, 4)`` pelvis orientation, wxyz.
        name: the base motion's label.
    """

    t: F
    hinges: F
    root_pos: F
    root_quat: F
    name: str = ""

    def __post_init__(self) -> None:
        T = self.t.shape[0]
        if T < 8:
            raise MappingError(f"base signals: the base motion needs at least 8 frames, got {T}")
        if self.hinges.shape != (T, len(JOINT_NAMES)) or self.root_pos.shape != (T, 3) \
                or self.root_quat.shape != (T, 4):
            raise MappingError(f"base signals: inconsistent shapes for {T} frames")

    def angle(self, name: str) -> F:
        return self.hinges[:, _HINGE[joint(name).name]]


@dataclass(frozen=True, eq=False)
class PairFit:
    """What was fitted for one (finger, joint) pair, kept for figures and inspection."""

    finger: str
    joint: str
    curves: dict[str, MappingCurve]
    samples: dict[str, tuple[F, F]]  # direction -> (x flex, y rad)
    joint_smooth: SmoothResult


@dataclass(frozen=True, eq=False)
class Capture:
    """The result of :func:`capture`: the mapping plus the intermediate signals (for plots)."""

    mapping: Mapping
    finger_smooth: dict[str, SmoothResult]
    sync: dict[str, SyncResult]
    pairs: dict[tuple[str, str], PairFit]


def _yaw_of(v: F) -> float:
    return float(np.arctan2(v[1], v[0]))


def _heading_quat(yaw: F) -> F:
    return axis_angle_quat(np.array([0.0, 0.0, 1.0]), yaw)


def base_cycle(base: BaseSignals, settings: SmoothingSettings, n: int = BASE_CYCLE_SAMPLES) -> BaseCycle:
    """Average the base motion over its cycles, indexed by the left hip's phase."""
    hip = smooth_signal(base.t, base.angle("left_hip_flex"), settings)
    ext = find_extrema(base.t, hip.x_smooth, period=hip.period)
    pits = ext.times[ext.kinds < 0]
    tips = ext.times[ext.kinds > 0]
    cycles = [(a, b, tips[(tips > a) & (tips < b)]) for a, b in itertools.pairwise(pits)]
    cycles = [(a, b, tp[0]) for a, b, tp in cycles if tp.size == 1]
    if not cycles:
        raise MappingError("base motion: not one full gait cycle (left hip pit to pit) was found")
    tip_phase = float(np.mean([(tp - a) / (b - a) for a, b, tp in cycles]))
    vel = np.gradient(base.root_pos[:, :2], base.t, axis=0)
    heading = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    k = max(3, round(hip.period / np.median(np.diff(base.t))))
    heading = np.convolve(np.pad(heading, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, "valid")
    tilt = quat_mul(_heading_quat(-heading), base.root_quat)
    phases = np.arange(n) / n
    acc_h, acc_z, acc_q = [], [], []
    for a, b, tp in cycles:
        # Time of each phase sample in this cycle: pit->tip spans [0, tip_phase], tip->pit the rest.
        ts = np.where(phases < tip_phase, a + phases / tip_phase * (tp - a),
                      tp + (phases - tip_phase) / (1 - tip_phase) * (b - tp))
        acc_h.append(np.stack([np.interp(ts, base.t, base.hinges[:, i]) for i in range(len(JOINT_NAMES))], 1))
        acc_z.append(np.interp(ts, base.t, base.root_pos[:, 2]))
        q = np.stack([np.interp(ts, base.t, tilt[:, i]) for i in range(4)], 1)
        acc_q.append(q * np.sign(q[:, :1] + 1e-12))
    q = np.mean(acc_q, axis=0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    a0, b1 = cycles[0][0], cycles[-1][1]
    disp = np.interp(b1, base.t, base.root_pos[:, 0]) - np.interp(a0, base.t, base.root_pos[:, 0]), \
        np.interp(b1, base.t, base.root_pos[:, 1]) - np.interp(a0, base.t, base.root_pos[:, 1])
    speed = float(np.hypot(*disp) / (b1 - a0))
    period = float(np.mean([b - a for a, b, _ in cycles]))
    return BaseCycle(np.mean(acc_h, axis=0), np.mean(acc_z, axis=0), q, tip_phase, period, speed)


def _bridge(t: F, x: F, ok: NDArray[np.bool_]) -> F:
    """Fill untracked samples of ``x (T, k)`` by linear interpolation over the tracked ones."""
    return np.stack([np.interp(t, t[ok], x[ok, i]) for i in range(x.shape[1])], 1)


def wrist_rise(t: F, z: F, desk_tau_s: float | None = None) -> F:
    """``(T,)`` the wrist's rise (m) above the desk level, by the streaming mapper's rule: the level
    follows the wrist down at once and up with time constant ``desk_tau_s`` (default the mapper's
    :data:`~simglove.mapping.perform.DESK_TAU_S`). ``t (T,)`` s, ``z (T,)`` m."""

    tau = DESK_TAU_S if desk_tau_s is None else desk_tau_s
    out = np.empty(len(z))
    desk, t_last = None, None
    for i, (ti, zi) in enumerate(zip(np.asarray(t, float).tolist(), np.asarray(z, float).tolist(),
                                     strict=True)):
        dt = 0.0 if t_last is None else max(ti - t_last, 0.0)
        t_last = ti
        if desk is None or zi < desk:
            desk = zi
        else:
            desk += min(1.0, dt / tau) * (zi - desk)
        out[i] = zi - desk
    return out


def root_scale(base: BaseSignals, take: GloveTake, base_speed: float) -> RootScale:
    """Body-vs-wrist travel: the scale and heading offset that turn wrist motion into root motion."""
    ok = np.asarray(take.tracked, bool)
    if ok.sum() < max(4, 0.1 * take.n_frames):
        raise MappingError(f"wrist tracking: only {int(ok.sum())} of {take.n_frames} frames are tracked; "
                           "the wrist → root scale needs the wrist's path (check the tracker/LEDs)")
    w = _bridge(np.asarray(take.t), np.asarray(take.wrist_pos), ok)
    span = take.t[-1] - take.t[0]
    d = w[-1, :2] - w[0, :2]
    wrist_speed = float(np.hypot(*d) / span)
    if wrist_speed < 1e-3:
        raise MappingError(f"wrist tracking: the wrist did not travel during the capture "
                           f"({wrist_speed * 1000:.2f} mm/s); move it along with the body")
    bd = base.root_pos[-1, :2] - base.root_pos[0, :2]
    # Vertical: the body's bob against the wrist's (both detrended), clipped to a sane 2..30.
    bz = base.root_pos[:, 2] - np.polyval(np.polyfit(base.t, base.root_pos[:, 2], 1), base.t)
    wz = w[:, 2] - np.polyval(np.polyfit(take.t, w[:, 2], 1), take.t)
    lift = float(np.clip(np.std(bz) / max(float(np.std(wz)), 1e-4), 2.0, 30.0))
    # The hand's own bob while mimicking a walk is not a lift (the legs bob the body already).

    bob = float(np.percentile(wrist_rise(np.asarray(take.t), w[:, 2]), 99.0))
    return RootScale(scale=base_speed / wrist_speed, heading_offset=_yaw_of(bd) - _yaw_of(d),
                     wrist_height=float(np.mean(w[:, 2])), wrist_speed=wrist_speed, lift_scale=lift,
                     lift_deadband=max(LIFT_DEADBAND_M, bob))


def typical_range(t: F, x: F, sync: SyncResult) -> tuple[float, float]:
    """The finger's typical (pit, tip) flex: medians over the matched extrema of the signal as the
    streaming mapper sees it (its centred moving average, :func:`~simglove.mapping.online.tracker_frames`
    at the take's rate), so the reproduction stage compares like with like when it decides whether
    Eq. (1) applies."""
    k = tracker_frames(1.0 / float(np.median(np.diff(t))))[0] if t.size > 1 else SMOOTH_FRAMES
    xs = np.convolve(np.pad(x, (k // 2, k // 2), mode="edge"), np.ones(k) / k, mode="valid")
    r = max(1, k // 2)
    vals = []
    for te, kind in zip(sync.t_finger, sync.kinds, strict=True):
        i = int(np.clip(np.searchsorted(t, te), 0, t.size - 1))
        win = xs[max(0, i - r): i + r + 1]
        vals.append((win.max() if kind > 0 else win.min(), kind))
    tips = [v for v, k_ in vals if k_ > 0]
    pits = [v for v, k_ in vals if k_ < 0]
    return float(np.median(pits)), float(np.median(tips))


def _timing_joint(joints: tuple[str, ...]) -> str:
    """The joint whose extrema synchronise a finger: its hip flexion, else its first joint."""
    return next((j for j in joints if j.endswith("hip_flex")), joints[0])


def capture(
    base: BaseSignals,
    take: GloveTake,
    *,
    topology: Topology | None = None,
    settings: SmoothingSettings | None = None,
    expected_lag: float = 0.15,
    provenance: dict[str, Any] | None = None,
    data_residual: bool = True,
) -> Capture:
    """Build the mapping from ``base`` and a ``take`` of the hand mimicking it.

    ``data_residual``: also learn what the mapper still misses on this take, by the finger's recent
    course (:mod:`simglove.mapping.data_residual`); ``False`` leaves the curves and phase residuals alone.
    """
    topo = topology or Topology.default()
    s = settings or SmoothingSettings()
    if take.n_frames < 16:
        raise MappingError(f"glove take: {take.n_frames} frames is too short for a capture")
    t = np.asarray(take.t)
    cycle = base_cycle(base, s)
    finger_smooth: dict[str, SmoothResult] = {}
    syncs: dict[str, SyncResult] = {}
    pairs: dict[tuple[str, str], PairFit] = {}
    curves: dict[tuple[str, str], dict[str, MappingCurve]] = {}
    domains: dict[str, tuple[float, float]] = {}
    for finger in topo.fingers:
        x = np.asarray(take.flex)[:, FINGERS.index(finger)]
        try:
            fs = smooth_signal(t, x, s)
        except MappingError as exc:
            raise MappingError(f"{finger} finger: {exc}") from None
        ref = _timing_joint(topo.joints_of(finger))
        js = smooth_signal(base.t, base.angle(ref), s)
        try:
            sync = sync_extrema(find_extrema(t, fs.x_smooth, period=fs.period),
                                find_extrema(base.t, js.x_smooth, period=js.period),
                                expected_lag=expected_lag, period=js.period)
        except MappingError as exc:
            raise MappingError(f"{finger} finger vs {ref}: {exc}") from None
        finger_smooth[finger], syncs[finger] = fs, sync
        masks = {d: sync.mask(t, d) for d in ("rising", "falling")}
        domains[finger] = typical_range(t, x, sync)
        targets: dict[str, tuple[dict[str, MappingCurve], F]] = {}
        for jn in topo.joints_of(finger):
            jsm = js if jn == ref else smooth_signal(base.t, base.angle(jn), s)
            fitted: dict[str, MappingCurve] = {}
            samples: dict[str, tuple[F, F]] = {}
            target = jsm(sync.warp(t))  # the joint at every finger frame, after the time warp
            for d, m in masks.items():
                xs = fs.x_smooth[m]
                ys = target[m]
                if xs.size < 8:
                    raise MappingError(f"{finger} → {jn}: no complete {d} half-cycle was matched")
                fitted[d] = fit_mapping_curve(xs, ys, direction=d, y_limits=joint(jn).range)  # type: ignore[arg-type]
                samples[d] = (xs, ys)
            targets[jn] = (fitted, target)
            pairs[(finger, jn)] = PairFit(finger, jn, fitted, samples, jsm)
        for jn, res in phase_residuals(t, x, sync, targets, take.rate_hz).items():
            fitted = {d: c.with_phase_residual(res[d]) for d, c in targets[jn][0].items()}
            curves[(finger, jn)] = fitted
            pairs[(finger, jn)] = replace(pairs[(finger, jn)], curves=fitted)
    root = root_scale(base, take, cycle.speed)
    prov = {"base_motion": base.name, "take_source": take.source, "take_device": take.device,
            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            **(provenance or {})}
    mapping = Mapping(topology=topo, curves=curves, finger_domains=domains, base=cycle, root=root,
                      smoothing=s, sync={f: r.report() for f, r in syncs.items()},
                      calibration=np.asarray(take.calibration, dtype=np.int64), provenance=prov)
    if data_residual:
        mapping = replace(mapping, data_residual=learn_data_residual(mapping, take, base, syncs))
    return Capture(mapping, finger_smooth, syncs, pairs)
