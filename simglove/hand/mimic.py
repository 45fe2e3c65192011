"""Mimic mode (the paper's capture stage): a person finger-walks along with a motion on screen.

The base motion reaches this module as a :class:`MimicReference` (leg phase signals and the root
path; ``simglove`` builds one from a ``Motion``, this module does not depend on the body code). The
performer

* takes each leg's phase from its hip flexion (band-pass around the gait frequency, then the
  Hilbert transform: phase 0 = the hip's fundamental at its most flexed), index with the left leg,
  middle with the right;
* reacts late: the screen time it follows is ``t - lag(t)``, ``lag`` drifting slowly around
  ``mimic.delay_s`` by up to ``mimic.delay_drift_s``;
* moves its own way: the fingers keep the performer's symmetric walking profile (its bend rises
  and falls alike while the knee's does not, the paper's Fig. 5) at the performer's own amplitude,
  timed so that the bend's fundamental peaks with the hip flexion's; plus the scenario's phase
  jitter, tremor and twitches;
* carries the wrist along the root path, scaled down to the desk (finger stride ``gait.stride_m``
  per body stride, less if the path would not fit in ``mimic.desk_extent_m``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, hilbert, sosfiltfilt

from simglove.errors import ScenarioError, ValidationError
from simglove.hand.model import ACTUATORS, HandModel
from simglove.hand.plan import GaitDrive, plan_motion, smooth_noise
from simglove.hand.scenario import NoiseParams, Scenario

FloatArray = NDArray[np.float64]

#: How long the simulated fingers take to follow a change of their targets (the position
#: actuators' closed loop, ~12 Hz, seen as a delay of the bend's fundamental at gait frequencies);
#: measured on hand.xml (tests/test_hand_mimic.py guards the sum). The performer plans that much
#: earlier, so the configured ``delay_s`` is the lag between screen and glove.
FINGER_RESPONSE_S = 0.032


@dataclass(frozen=True, eq=False)
class MimicReference:
    """What the performer sees of the base motion.

    Attributes:
        t: ``(T,)`` seconds, strictly increasing.
        left_hip_flex: ``(T,)`` left hip flexion, radians (positive = thigh forward).
        right_hip_flex: ``(T,)`` right hip flexion, radians.
        root_pos: ``(T, 3)`` root (pelvis) position, metres, world frame (Z up).
        root_yaw: ``(T,)`` root heading about Z, radians (unwrapped or not).
        name: label for reports.
    """

    t: FloatArray
    left_hip_flex: FloatArray
    right_hip_flex: FloatArray
    root_pos: FloatArray
    root_yaw: FloatArray
    name: str = "reference"

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 16:
            raise ValidationError(f"MimicReference.t must have shape (T>=16,), got {t.shape}")
        n = t.shape[0]
        if np.any(np.diff(t) <= 0.0):
            raise ValidationError("MimicReference.t must increase strictly")
        if t[-1] - t[0] < 1.0:
            raise ValidationError("MimicReference must span at least 1 s")
        arrays = {"t": t}
        for name, shape in (
            ("left_hip_flex", (n,)), ("right_hip_flex", (n,)), ("root_pos", (n, 3)),
            ("root_yaw", (n,)),
        ):
            a = np.array(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise ValidationError(f"MimicReference.{name} must have shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValidationError(f"MimicReference.{name} has NaN/inf")
            arrays[name] = a
        arrays["root_yaw"] = np.unwrap(arrays["root_yaw"])
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def duration(self) -> float:
        """Seconds from first to last sample."""
        return float(self.t[-1] - self.t[0])

    @classmethod
    def synthetic(
        cls,
        *,
        duration_s: float = 12.0,
        gait_hz: float = 1.0,
        speed_m_s: float = 1.3,
        fps: float = 120.0,
        turn_deg_s: float = 0.0,
    ) -> MimicReference:
        """A synthetic walk (``builtin:walk``): asymmetric, knee-like hip profiles.

        The hip flexes quickly and extends slowly (a skewed cycle plus a second harmonic), the right
        leg half a cycle after the left; the root walks at ``speed_m_s`` with gait-locked sway and
        bob, turning at ``turn_deg_s``.
        """
        t = np.arange(0.0, duration_s + 0.5 / fps, 1.0 / fps)
        w = 2.0 * np.pi * gait_hz

        def hip(phase: FloatArray) -> FloatArray:
            x = phase + 0.55 * np.sin(phase)  # skew: fast flexion, slow extension
            return np.radians(10.0 + 20.0 * np.cos(x) + 4.0 * np.cos(2.0 * x + 0.6))

        left = hip(w * t)
        right = hip(w * t - np.pi)
        yaw = np.radians(turn_deg_s) * t
        heading_x = np.cumsum(np.cos(yaw)) * speed_m_s / fps
        heading_y = np.cumsum(np.sin(yaw)) * speed_m_s / fps
        sway = 0.02 * np.sin(w * t)
        root = np.column_stack(
            [
                heading_x - sway * np.sin(yaw),
                heading_y + sway * np.cos(yaw),
                0.95 + 0.02 * np.cos(2.0 * w * t),
            ]
        )
        return cls(t=t, left_hip_flex=left, right_hip_flex=right, root_pos=root, root_yaw=yaw,
                   name="builtin:walk")


ReferenceLike = MimicReference | Callable[[], MimicReference]


def resolve_reference(ref: ReferenceLike | None) -> MimicReference:
    """A :class:`MimicReference` from itself or a zero-argument callable returning one."""
    if ref is None:
        raise ScenarioError("mimic mode needs a reference motion (MimicReference)")
    out = ref() if callable(ref) and not isinstance(ref, MimicReference) else ref
    if not isinstance(out, MimicReference):
        raise ScenarioError(f"reference must be a MimicReference, got {type(out).__name__}")
    return out


def gait_frequency(t: FloatArray, x: FloatArray, lo: float = 0.3, hi: float = 3.0) -> float:
    """Dominant frequency (Hz) of ``x(t)`` between ``lo`` and ``hi`` (zero-padded FFT peak)."""
    dt = float(np.median(np.diff(t)))
    y = x - x.mean()
    nfft = 1 << int(np.ceil(np.log2(len(y) * 8)))
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y)), nfft))
    f = np.fft.rfftfreq(nfft, dt)
    band = (f >= lo) & (f <= hi)
    if not np.any(band):
        raise ScenarioError("reference too short to find its gait frequency")
    return float(f[band][np.argmax(spec[band])])


def hip_phase(t: FloatArray, hip: FloatArray, freq: float) -> FloatArray:
    """Unwrapped phase (cycles) of a hip flexion signal; integers at the fundamental's maxima."""
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    sos = butter(2, [0.5 * freq, min(1.6 * freq, 0.45 * fs)], btype="bandpass", fs=fs, output="sos")
    y = sosfiltfilt(sos, hip - hip.mean())
    phase = np.unwrap(np.angle(hilbert(y))) / (2.0 * np.pi)
    # The Hilbert phase can wobble (even backwards) where the signal is weak or near the ends:
    # bound the phase rate to [0.5, 2] x the gait frequency and re-integrate from the middle.
    rate = np.clip(np.gradient(phase, t), 0.5 * freq, 2.0 * freq)
    steps = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)
    out = np.concatenate([[0.0], np.cumsum(steps)])
    mid = len(t) // 2
    return out - out[mid] + phase[mid]


def _extend(t: FloatArray, x: FloatArray, tq: FloatArray, edge_s: float) -> FloatArray:
    """``x`` at ``tq``: interpolation inside, linear extrapolation from the last ``edge_s`` outside."""
    out = np.interp(tq, t, x)
    k = max(2, int(np.searchsorted(t, t[0] + edge_s)))
    lo_slope = (x[k - 1] - x[0]) / (t[k - 1] - t[0])
    j = min(len(t) - 2, int(np.searchsorted(t, t[-1] - edge_s)))
    hi_slope = (x[-1] - x[j]) / (t[-1] - t[j])
    out = np.where(tq < t[0], x[0] + lo_slope * (tq - t[0]), out)
    return np.where(tq > t[-1], x[-1] + hi_slope * (tq - t[-1]), out)


def bend_peak_phase(hm: HandModel, sc: Scenario) -> float:
    """Gait phase (cycles after touchdown) at which the index bend's fundamental peaks.

    From the planned joint targets of a steady, noise-free straight walk with ``sc.gait``.
    """
    g = replace(sc.gait, phase_jitter=0.0, amplitude_jitter=0.0, tremor_deg=0.0)
    quiet = replace(sc, mode="perform", gait=g, noise=NoiseParams(twitch_rate_hz=0.0),
                    duration_s=max(1.0, sc.duration_s))  # a short mimic is not a short performance
    period = 1.0 / g.cadence_hz
    t_drive = np.arange(-3.0 * period, 7.0 * period, 0.005)
    phase = np.column_stack([g.cadence_hz * t_drive, g.cadence_hz * t_drive + 0.5])
    heading = np.zeros_like(t_drive)
    xy = np.column_stack([g.speed_m_s * t_drive, np.zeros_like(t_drive)])
    drive = GaitDrive(t_drive, phase, xy, heading, np.ones((len(t_drive), 2)))
    t = np.arange(0.0, 4.0 * period, hm.timestep)
    plan = plan_motion(hm, quiet, drive, t, np.random.default_rng(0))
    ratio = hm.fingers["index"].dip_ratio
    bend = plan.ctrl[:, ACTUATORS.index("index_mcp")] + (1.0 + ratio) * plan.ctrl[
        :, ACTUATORS.index("index_pip")
    ]
    c = np.sum((bend - bend.mean()) * np.exp(-2j * np.pi * plan.phase[:, 0]))
    return float(np.mod(-np.angle(c) / (2.0 * np.pi), 1.0))  # bend ~ cos(2 pi (phase - peak))


class MimicDrive:
    """A mimic-mode drive builder (call it like :func:`~simglove.hand.performer.perform_drive`).

    Attributes:
        reference: the motion being mimicked.
        peak_phase: :func:`bend_peak_phase` of the scenario's gait.
        duration_s: take length, seconds.
    """

    def __init__(self, reference: MimicReference, peak_phase: float, duration_s: float) -> None:
        self.reference = reference
        self.peak_phase = float(peak_phase)
        self.duration_s = float(duration_s)
        self._lag: tuple[FloatArray, FloatArray] | None = None

    def lag(self, sc: Scenario, t: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Reaction lag (s) over ``t``: ``delay_s`` plus a bounded slow drift."""
        mp = sc.mimic
        wobble = smooth_noise(rng, t, mp.drift_period_s, 0.7, 1)[:, 0]
        return mp.delay_s + mp.delay_drift_s * np.tanh(wobble)

    def __call__(self, sc: Scenario, t: FloatArray, rng: np.random.Generator) -> GaitDrive:
        ref = self.reference
        g = sc.gait
        lag = self.lag(sc, t, rng)
        self._lag = (t, lag)
        # The lag is what a sensor sees; the fingers' own response takes FINGER_RESPONSE_S of it.
        screen = t - np.maximum(lag - FINGER_RESPONSE_S, 0.0) + ref.t[0]
        freq = gait_frequency(ref.t, ref.left_hip_flex)
        phases = []
        for hipsig in (ref.left_hip_flex, ref.right_hip_flex):
            ph = hip_phase(ref.t, hipsig, freq)
            phases.append(_extend(ref.t, ph, screen, 2.0 / freq) + self.peak_phase)
        jit = smooth_noise(rng, t, 1.0 / freq, g.phase_jitter, 2)
        phase = np.column_stack(phases) + jit
        if np.any(np.diff(phase, axis=0) <= 0.0):
            raise ScenarioError("reference hip phase does not advance; is it a walk?")
        # Root path: start at the origin heading +X, scaled to the desk.
        yaw0 = float(ref.root_yaw[0])
        c, s = np.cos(-yaw0), np.sin(-yaw0)
        rel = ref.root_pos[:, :2] - ref.root_pos[0, :2]
        path = np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]])
        # Low-pass the root path and yaw (the pelvis sways and twists each step; the hand does not).
        fs = 1.0 / float(np.median(np.diff(ref.t)))
        sos = butter(2, min(0.5 * freq, 0.45 * fs), fs=fs, output="sos")
        path = sosfiltfilt(sos, path, axis=0)
        yaw = sosfiltfilt(sos, ref.root_yaw - yaw0)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        body_stride = max(length / ref.duration / freq, 1e-6)  # metres per gait cycle
        scale = g.stride_m / body_stride
        inside = (ref.t - ref.t[0]) <= self.duration_s
        extent = float(np.max(np.ptp(path[inside], axis=0))) if np.any(inside) else 0.0
        if extent * scale > sc.mimic.desk_extent_m:
            scale = sc.mimic.desk_extent_m / extent
        xy = scale * np.column_stack(
            [_extend(ref.t, path[:, j], screen, 2.0 / freq) for j in range(2)]
        )
        heading = np.radians(sc.path.heading_deg) + _extend(ref.t, yaw, screen, 2.0 / freq)
        if sc.path.heading_deg:
            ch, sh = np.cos(np.radians(sc.path.heading_deg)), np.sin(np.radians(sc.path.heading_deg))
            xy = np.column_stack([ch * xy[:, 0] - sh * xy[:, 1], sh * xy[:, 0] + ch * xy[:, 1]])
        box = xy[(t >= 0.0) & (t <= self.duration_s)]
        xy = xy - 0.5 * (box.min(axis=0) + box.max(axis=0))
        lift = 1.0 + smooth_noise(rng, t, 1.0 / freq, g.amplitude_jitter, 2)
        return GaitDrive(t=t, phase=phase, xy=xy, heading=heading, lift_scale=np.clip(lift, 0.5, 1.5))

    def lag_of(self, tq: FloatArray) -> FloatArray:
        """The lag the last call drew, at times ``tq`` (s)."""
        if self._lag is None:
            raise ScenarioError("MimicDrive.lag_of called before the drive was built")
        t, lag = self._lag
        return np.interp(tq, t, lag)


def mimic_drive(hm: HandModel, sc: Scenario, reference: MimicReference) -> MimicDrive:
    """The drive builder for mimicking ``reference`` with scenario ``sc``."""
    if sc.gait.style == "hop":
        raise ScenarioError("mimic mode follows a walk: the gait style must be walk or run")
    duration = sc.duration_s if sc.duration_s > 0 else reference.duration
    freq = gait_frequency(reference.t, reference.left_hip_flex)
    at_ref = replace(sc, gait=replace(sc.gait, cadence_hz=float(np.clip(freq, 0.2, 5.0))))
    return MimicDrive(reference, bend_peak_phase(hm, at_ref), float(duration))
