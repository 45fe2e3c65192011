"""What the glove reads off the simulated hand: bend counts, a noisy tracked wrist, P5 reports.

Per output frame (``rate_hz``, 60 Hz by default):

* **bend** per finger: a resistive bend sensor along the finger reads its *summed* flexion (MCP +
  PIP + DIP; thumb CMC + MCP + IP) through a per-finger gain and offset (:class:`BendSensorModel`),
  plus noise of about one count (AR(1), the sensor's RC smoothing makes it slightly correlated), a
  slow drift, and 6-bit quantisation (round, clip to 0..63);
* **wrist** pose: the simulated palm, moved from the desk frame to the take frame by the fixed
  :data:`DESK_TO_TAKE` translation, plus tracker noise (millimetres, a degree);
* **dropouts**: Poisson-timed intervals in which all but at most two LEDs are hidden, so the decoder
  itself reports ``tracked = False`` (as when the hand turns its LEDs away from the tower).

Every frame is packed by :func:`~simglove.glove.p5_codec.encode_report` and decoded by the real
:class:`~simglove.glove.p5_codec.P5Decoder`, so a virtual take is exactly what the hardware path
would produce (position quantisation, the decoder's pose fit and all).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simglove.errors import ValidationError
from simglove.glove.p5_batch import decode_batch
from simglove.glove.p5_codec import REPORT_LEN, P5Decoder, encode_report
from simglove.glove.p5_geometry import N_LEDS
from simglove.glove.source import FINGERS
from simglove.glove.take import GloveTake
from simglove.hand.model import BEND_JOINTS, HandModel
from simglove.hand.plan import smooth_noise
from simglove.hand.scenario import Scenario
from simglove.motion.rotations import axis_angle_quat, quat_mul, quat_normalize

FloatArray = NDArray[np.float64]

#: Desk frame -> take frame. The axes agree (the tower stands at the far end of the desk, so the
#: desk's +X points at it); the desk centre is 0.65 m in front of the tower (take X = -0.25: the
#: tower axis is at X = +0.40) and the desk top 0.10 m below the heads' midpoint.
DESK_TO_TAKE: FloatArray = np.array([-0.25, 0.0, -0.10])
DESK_TO_TAKE.setflags(write=False)

#: Time constant of the bend sensor noise correlation, seconds.
BEND_NOISE_TAU_S = 0.03
#: Slow bend drift: knots every this many seconds, amplitude in counts (rms).
BEND_DRIFT_KNOT_S = 8.0
BEND_DRIFT_COUNTS = 0.4
#: At most this many LEDs stay visible during a dropout (< 3 cannot be fitted).
DROPOUT_VISIBLE_MAX = 2


def _fist_sums(hm: HandModel) -> FloatArray:
    """Summed flexion (rad) of a full fist per finger, from the joint upper limits (DIP coupled)."""
    m = hm.model
    out = []
    for f in FINGERS:
        total = 0.0
        for j in BEND_JOINTS[f]:
            jid = m.joint(j).id
            hi = float(m.jnt_range[jid][1])
            if j.endswith("_dip"):
                pip = m.joint(j.replace("_dip", "_pip")).id
                hi = min(hi, hm.fingers["index"].dip_ratio * float(m.jnt_range[pip][1]))
            total += hi
        out.append(total)
    return np.array(out)


@dataclass(frozen=True)
class BendSensorModel:
    """Linear bend sensors: ``count = offset + gain * summed_flexion`` per finger (thumb..little).

    Attributes:
        offset: ``(5,)`` counts read with the finger straight.
        fist: ``(5,)`` counts read in a full fist (so ``gain = (fist - offset) / fist_sum``).
    """

    offset: tuple[float, ...] = (4.0, 3.0, 5.0, 4.0, 6.0)
    fist: tuple[float, ...] = (57.0, 60.0, 61.0, 59.0, 58.0)

    def __post_init__(self) -> None:
        if len(self.offset) != 5 or len(self.fist) != 5:
            raise ValidationError("BendSensorModel needs 5 offsets and 5 fist counts")
        for a, b in zip(self.offset, self.fist, strict=True):
            if not (0.0 <= a < b <= 63.0):
                raise ValidationError(
                    f"bend sensor range must satisfy 0 <= straight < fist <= 63, got {a}, {b}"
                )

    @property
    def calibration(self) -> NDArray[np.int32]:
        """``(5, 2)`` int [straight, fist] counts: what a calibration pass would record."""
        return np.round(np.column_stack([self.offset, self.fist])).astype(np.int32)

    def counts(self, summed: FloatArray, fist_sums: FloatArray) -> FloatArray:
        """Noise-free analogue counts ``(T, 5)`` from summed flexion ``(T, 5)`` rad."""
        off = np.asarray(self.offset)
        gain = (np.asarray(self.fist) - off) / fist_sums
        return off + gain * summed


def summed_flexion(hm: HandModel, sensordata: FloatArray) -> FloatArray:
    """``(N, 5)`` summed flexion per finger (take order), radians, from the joint sensors."""
    return np.column_stack(
        [sum(hm.sensor(sensordata, j)[:, 0] for j in BEND_JOINTS[f]) for f in FINGERS]
    )


def _interp_rows(t_src: FloatArray, x: FloatArray, t_dst: FloatArray) -> FloatArray:
    return np.column_stack([np.interp(t_dst, t_src, x[:, j]) for j in range(x.shape[1])])


def dropout_mask(
    t: FloatArray, rate_hz: float, mean_s: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """``(T,)`` True where the tracker is blind: Poisson starts, exponential lengths (>= 1 frame)."""
    span = float(t[-1] - t[0]) if t.shape[0] > 1 else 0.0
    count = int(rng.poisson(rate_hz * span)) if rate_hz > 0 else 0
    starts = rng.uniform(float(t[0]), float(t[-1]), size=count)
    frame = float(t[1] - t[0]) if t.shape[0] > 1 else 0.0
    lengths = np.maximum(rng.exponential(max(mean_s, 1e-9), size=count), frame)
    mask = np.zeros(t.shape[0], dtype=bool)
    for s0, ln in zip(starts, lengths, strict=True):
        mask |= (t >= s0) & (t < s0 + ln)
    return mask


@dataclass(frozen=True, eq=False)
class GloveSignals:
    """The virtual glove's output.

    Attributes:
        arrays: decoded take arrays (``t, flex, flex_raw, wrist_pos, wrist_quat, tracked,
            buttons``), exactly as :func:`~simglove.glove.p5_batch.decode_batch` returns them.
        reports: ``(T, 24)`` uint8 P5 input reports, as the hardware would send them.
        calibration: ``(5, 2)`` int [straight, fist] counts per finger.
        dropout: ``(T,)`` bool, frames whose LEDs were hidden on purpose.
        rate_hz: frame rate.
        bend_analogue: ``(T, 5)`` counts before quantisation (for tests).
    """

    arrays: dict[str, NDArray]
    reports: NDArray[np.uint8]
    calibration: NDArray[np.int32]
    dropout: NDArray[np.bool_]
    rate_hz: float
    bend_analogue: FloatArray


def glove_signals(
    hm: HandModel,
    sc: Scenario,
    t_sim: FloatArray,
    sensordata: FloatArray,
    duration_s: float,
    rng: np.random.Generator,
    *,
    rate_hz: float | None = None,
    bend_model: BendSensorModel | None = None,
) -> GloveSignals:
    """Synthesise the glove's reports from a simulation and decode them.

    Args:
        hm: the hand model. sc: the scenario (noise levels).
        t_sim: ``(N,)`` physics times, s. sensordata: ``(N, ns)`` MuJoCo sensors at ``t_sim``.
        duration_s: take length; frames at ``k / rate`` for ``k / rate < duration_s``.
        rng: random generator (advanced in a fixed order).
        rate_hz: output rate (default ``sc.rate_hz``). bend_model: the sensors (default
            :class:`BendSensorModel`).

    Returns:
        the reports, the decoded take arrays and what was injected (:class:`GloveSignals`).
    """
    rate = float(sc.rate_hz if rate_hz is None else rate_hz)
    bend = bend_model or BendSensorModel()
    nz = sc.noise
    n = int(np.floor(duration_s * rate - 1e-9)) + 1
    t = np.arange(n) / rate
    # -- draws, in a fixed order --------------------------------------------------------------
    white = rng.normal(size=(n, 5))
    drift = smooth_noise(rng, t, BEND_DRIFT_KNOT_S, BEND_DRIFT_COUNTS, 5)
    pos_noise = rng.normal(0.0, nz.tracker_mm * 1e-3, size=(n, 3))
    rot_noise = rng.normal(0.0, np.radians(nz.tracker_deg) / np.sqrt(3.0), size=(n, 3))
    blind = dropout_mask(t, nz.dropout_rate_hz, nz.dropout_s, rng)
    keep_counts = rng.integers(0, DROPOUT_VISIBLE_MAX + 1, size=n)
    keep_perm = np.argsort(rng.random(size=(n, N_LEDS)), axis=1)
    # -- bends --------------------------------------------------------------------------------
    summed = _interp_rows(t_sim, summed_flexion(hm, sensordata), t)
    rho = float(np.exp(-1.0 / (rate * BEND_NOISE_TAU_S)))
    ar = np.empty_like(white)
    ar[0] = white[0]
    innov = np.sqrt(1.0 - rho * rho)
    for i in range(1, n):
        ar[i] = rho * ar[i - 1] + innov * white[i]
    analogue = bend.counts(summed, _fist_sums(hm)) + nz.bend_counts * ar + drift
    flex_raw = np.clip(np.round(analogue), 0, 63).astype(np.int32)
    # -- wrist --------------------------------------------------------------------------------
    pos = _interp_rows(t_sim, hm.sensor(sensordata, "wrist_pos"), t) + DESK_TO_TAKE + pos_noise
    quat_sim = hm.sensor(sensordata, "wrist_quat")
    quat = quat_normalize(_interp_rows(t_sim, quat_sim, t))
    angle = np.linalg.norm(rot_noise, axis=1)
    axis = rot_noise / np.maximum(angle, 1e-12)[:, None]
    quat = quat_normalize(quat_mul(quat, axis_angle_quat(axis, angle)))
    # -- P5 reports through the real decoder ----------------------------------------------------
    cal = bend.calibration
    reports = np.empty((n, REPORT_LEN), dtype=np.uint8)
    all_leds = np.arange(N_LEDS)
    for i in range(n):
        hidden: tuple[int, ...] = ()
        if blind[i]:
            hidden = tuple(int(v) for v in all_leds[keep_perm[i, keep_counts[i] :]])
        reports[i] = np.frombuffer(
            encode_report(flex_raw[i], pos[i], quat[i], 0, hidden_leds=hidden), dtype=np.uint8
        )
    arrays = decode_batch(P5Decoder(calibration=cal), reports, t)
    return GloveSignals(
        arrays=arrays, reports=reports, calibration=cal, dropout=blind, rate_hz=rate,
        bend_analogue=analogue,
    )


def make_take(sig: GloveSignals, sc: Scenario, seed: int) -> GloveTake:
    """The :class:`GloveTake` of ``sig``, labelled ``virtual:<scenario>``."""
    return GloveTake(
        **sig.arrays,
        rate_hz=sig.rate_hz,
        device=f"virtual:{sc.name}",
        calibration=sig.calibration,
        source=f"simglove.hand scenario={sc.name} mode={sc.mode} seed={seed}",
    )
