"""P5 input report 1: stateless bit unpacking, the encoder, and the stateful decoder.

Pure (no hidapi). Layout (protocol notes, section 3): bit ``n`` is in byte ``n // 8`` with weight
``2**(7 - n % 8)``; bends index, middle, ring, pinky, thumb (6 bits each) at bit 8; buttons (4) at
40; four LED numbers (4 each) at 44; four 30-bit slots at ``60 + 30 s`` holding the signed 10-bit
readings ``v2`` (upper vertical), ``v1`` (lower vertical), ``h`` (horizontal).

:func:`encode_report` inverts :class:`P5Decoder` to the quantisation step, so synthetic frames (the
virtual hand) go through the very same decode path as the hardware. Pose maths, frames and what is
approximate: :mod:`simglove.glove.p5_geometry`. Batch decoding: :mod:`simglove.glove.p5_batch`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from simglove.errors import ReportError, ValidationError
from simglove.glove.p5_fit import fit_pose, fit_pose_one
from simglove.glove.p5_geometry import N_LEDS, P5Geometry
from simglove.glove.source import P5_DEFAULT_CALIBRATION, GloveFrame

REPORT_ID = 1
REPORT_LEN = 24
N_SLOTS = 4
EMPTY_LED = 15
#: Readings beyond this magnitude (section 3: "at least +-615") are outside the tower's view.
MAX_READING = 615
#: Pairwise-distance tolerance of the LED check (section 4.3), relative.
DISTANCE_TOL = 0.2
#: Overflow-correction thresholds (section 3).
_WRAP_EDGE, _WRAP_JUMP = 409, 670
_P5_TO_TAKE = (4, 0, 1, 2, 3)  # take finger i is P5 bend _P5_TO_TAKE[i]


class RawReport(NamedTuple):
    """Stateless fields of one input report 1.

    Attributes:
        bends: P5 order (index, middle, ring, pinky, thumb), 0..63.
        buttons: bit field, A = 1, B = 2, C = 4, D = 8.
        leds: LED number per slot; 8..15 (bit 3 set) marks an empty slot.
        readings: per slot ``(v2, v1, h)``, signed 10-bit as sent (not overflow-corrected).
    """

    bends: tuple[int, int, int, int, int]
    buttons: int
    leds: tuple[int, int, int, int]
    readings: tuple[tuple[int, int, int], ...]

    @property
    def flex_raw(self) -> tuple[int, int, int, int, int]:
        """Bends in simglove order (thumb, index, middle, ring, little)."""
        b = self.bends
        return (b[4], b[0], b[1], b[2], b[3])

    @property
    def visible(self) -> list[int]:
        """Slots holding an LED (number 0..7)."""
        return [s for s in range(N_SLOTS) if self.leds[s] < 8]


def _s10(v: int) -> int:
    return v - 1024 if v & 512 else v


def decode_report(report: bytes | bytearray | Sequence[int]) -> RawReport:
    """Unpack one 24-byte report (ID byte included). Raises :class:`ReportError` if malformed."""
    if not isinstance(report, (bytes, bytearray)):
        report = bytes(report)
    if len(report) != REPORT_LEN:
        raise ReportError(f"P5 report must be {REPORT_LEN} bytes, got {len(report)}")
    if report[0] != REPORT_ID:
        raise ReportError(f"P5 report ID must be {REPORT_ID}, got {report[0]}")
    n = int.from_bytes(report, "big")
    bends = (n >> 178 & 63, n >> 172 & 63, n >> 166 & 63, n >> 160 & 63, n >> 154 & 63)
    leds = (n >> 144 & 15, n >> 140 & 15, n >> 136 & 15, n >> 132 & 15)
    readings = []
    for s in range(N_SLOTS):
        d = n >> (102 - 30 * s)
        readings.append((_s10(d >> 20 & 1023), _s10(d >> 10 & 1023), _s10(d & 1023)))
    return RawReport(bends, n >> 148 & 15, leds, tuple(readings))  # type: ignore[arg-type]


def pack_report(
    bends: Sequence[int], buttons: int, leds: Sequence[int], readings: Sequence[Sequence[int]]
) -> bytes:
    """Inverse of :func:`decode_report`: P5-order fields -> 24 bytes; readings wrap to 10 bits."""
    if len(bends) != 5 or any(not 0 <= int(b) <= 63 for b in bends):
        raise ValidationError(f"bends must be 5 integers in 0..63, got {list(bends)}")
    if not 0 <= int(buttons) <= 15:
        raise ValidationError(f"buttons must be in 0..15, got {buttons}")
    leds = list(leds) + [EMPTY_LED] * (N_SLOTS - len(leds))
    readings = [tuple(r) for r in readings] + [(0, 0, 0)] * (N_SLOTS - len(readings))
    if len(leds) != N_SLOTS or any(not 0 <= int(v) <= 15 for v in leds):
        raise ValidationError(f"at most {N_SLOTS} LED numbers in 0..15, got {leds}")
    n = REPORT_ID
    for b in bends:
        n = n << 6 | int(b)
    n = (n << 2) << 4 | int(buttons)
    for v in leds:
        n = n << 4 | int(v)
    for r in readings[:N_SLOTS]:
        for v in r:
            n = n << 10 | (int(v) & 1023)
    return (n << 12).to_bytes(REPORT_LEN, "big")


def encode_report(
    flex_raw: ArrayLike,
    wrist_pos: ArrayLike,
    wrist_quat: ArrayLike,
    buttons: int = 0,
    *,
    hidden_leds: Sequence[int] = (),
    geometry: P5Geometry | None = None,
) -> bytes:
    """The report the P5 would send for this frame.

    Places the reference LEDs at the wrist pose (take frame, metres, wxyz), projects them into tower
    readings (inverse of the section 4.2 triangulation), keeps LEDs not in ``hidden_leds`` whose
    readings are within +-:data:`MAX_READING`, takes the 4 nearest the tower (the brightest) in
    slot order, rounds each reading and wraps it to 10-bit two's complement.

    Args:
        flex_raw: ``(5,)`` ints 0..63, thumb..little.
        wrist_pos: ``(3,)`` metres. wrist_quat: ``(4,)`` unit wxyz.
        buttons: 0..15. hidden_leds: LED numbers (0..7) to leave out (occlusion).
    """
    g = geometry if geometry is not None else P5Geometry.default()
    fr = np.asarray(flex_raw)
    if fr.shape != (5,) or fr.dtype.kind not in "iuf" or np.any(fr != np.round(fr)):
        raise ValidationError(f"flex_raw must be 5 integers in 0..63, got {flex_raw!r}")
    raw = [int(v) for v in fr.tolist()]
    pos = np.asarray(wrist_pos, dtype=np.float64).tolist()
    quat = np.asarray(wrist_quat, dtype=np.float64).tolist()
    if np.shape(pos) != (3,) or np.shape(quat) != (4,):
        raise ValidationError(f"wrist_pos must be (3,), wrist_quat (4,); got {pos}, {quat}")
    (px, py, pz), (w, x, y, z) = pos, quat
    if not all(math.isfinite(v) for v in (px, py, pz, w, x, y, z)):
        raise ValidationError(f"wrist pose must be finite, got {wrist_pos!r}, {wrist_quat!r}")
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not abs(norm - 1.0) < 1e-6:
        raise ValidationError(f"wrist_quat must be a unit quaternion, norm is {norm:.6f}")
    hidden = {int(i) for i in hidden_leds}
    D, tl, tu = g.separation, g.tan_lo, g.tan_up
    cand = []
    for led, (qx, qy, qz) in enumerate(g.leds_list):
        if led in hidden:
            continue
        # LED position: p + R(q) Q (quaternion rotation written out)
        tx, ty, tz = 2.0 * (y * qz - z * qy), 2.0 * (z * qx - x * qz), 2.0 * (x * qy - y * qx)
        X = px + qx + w * tx + y * tz - z * ty
        Y = py + qy + w * ty + z * tx - x * tz
        Z = pz + qz + w * tz + x * ty - y * tx
        dx = 2.0 * D - X
        if dx <= 1e-6:
            continue
        R = math.hypot(dx, Y)
        tlo, tup = (Z + 0.5 * D) / R, (Z - 0.5 * D) / R
        den_lo, den_up = 1.0 + tlo * tl, 1.0 + tup * tu
        if den_lo <= 0.0 or den_up <= 0.0:
            continue
        r = (512.0 * (tup - tu) / den_up, 512.0 * (tlo - tl) / den_lo, 512.0 * Y / dx)
        if max(abs(r[0]), abs(r[1]), abs(r[2])) > MAX_READING:
            continue
        cand.append((dx, led, (round(r[0]), round(r[1]), round(r[2]))))
    cand.sort()  # nearest the tower first (stable by LED number on ties)
    chosen = cand[:N_SLOTS]
    bends = [raw[1], raw[2], raw[3], raw[4], raw[0]]
    return pack_report(bends, int(buttons), [c[1] for c in chosen], [c[2] for c in chosen])


class P5Decoder:
    """Stateful decoder: overflow correction, LED checks, pose fit, calibration.

    Args:
        geometry: tower and glove (default: the captured one; the driver reads it from the glove).
        calibration: ``(5, 2)`` [straight, fist] raw counts per finger, thumb..little.
        distance_tol: relative pairwise-distance tolerance of the LED check.

    ``tracked`` is False when fewer than 3 LEDs survive the checks (or they are nearly collinear);
    the pose then repeats the last valid one (origin / identity before the first).
    """

    def __init__(
        self,
        geometry: P5Geometry | None = None,
        calibration: ArrayLike | None = None,
        *,
        distance_tol: float = DISTANCE_TOL,
    ) -> None:
        self.geometry = geometry if geometry is not None else P5Geometry.default()
        cal = np.asarray(P5_DEFAULT_CALIBRATION if calibration is None else calibration)
        if cal.shape != (5, 2) or np.any(cal[:, 0] == cal[:, 1]):
            raise ValidationError(f"calibration must be (5, 2) with straight != fist, got {cal}")
        self.calibration = cal.astype(np.int32)
        c = self.calibration.tolist()
        self._cal = [(lo, 1.0 / (hi - lo)) for lo, hi in c]
        self.distance_tol = float(distance_tol)
        self._ref = self.geometry.leds.tolist()
        self._ref_dist = self.geometry.ref_dist.tolist()
        self.reset()

    def reset(self) -> None:
        """Forget the reading history and the last pose (e.g. after a reconnect)."""
        self.prev: list[list[int] | None] = [None] * N_LEDS
        self._pos = np.zeros(3)
        self._quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.n_reports = 0
        self.n_tracked = 0

    def forget_readings(self) -> None:
        """Forget the reading history (overflow correction) but keep the last pose and counters:
        after a gap (a reconnect) old readings say nothing about new ones."""
        self.prev = [None] * N_LEDS

    def with_geometry(self, geometry: P5Geometry) -> P5Decoder:
        """A decoder for ``geometry`` (another glove or tower) that carries this one's calibration,
        tolerance, last pose and counters over; the reading history is not carried."""
        new = P5Decoder(geometry, self.calibration, distance_tol=self.distance_tol)
        new._pos, new._quat = self._pos, self._quat
        new.n_reports, new.n_tracked = self.n_reports, self.n_tracked
        return new

    def correct(self, led: int, reading: tuple[int, int, int]) -> list[int]:
        """Section 3 overflow correction of one LED's readings against its previous ones."""
        prev = self.prev[led]
        out = list(reading)
        if prev is not None:
            for k in range(3):
                new, old = out[k], prev[k]
                if new <= -_WRAP_EDGE and old - new >= _WRAP_JUMP:
                    out[k] = new + 1024
                elif new >= _WRAP_EDGE and old - new <= -_WRAP_JUMP:
                    out[k] = new - 1024
        self.prev[led] = out
        return out

    def led_points(self, raw: RawReport) -> tuple[list[int], list[tuple[float, float, float]]]:
        """Visible LEDs (first slot wins) and their take-frame points, before the LED check."""
        g = self.geometry
        D, tl, tu = g.separation, g.tan_lo, g.tan_up
        leds: list[int] = []
        pts: list[tuple[float, float, float]] = []
        hist = self.prev
        for s in range(N_SLOTS):
            led = raw.leds[s]
            if led >= 8 or led in leds:
                continue
            v2, v1, h = reading = raw.readings[s]
            old = hist[led]
            if old is not None and (abs(v2) >= _WRAP_EDGE or abs(v1) >= _WRAP_EDGE
                                    or abs(h) >= _WRAP_EDGE):
                v2, v1, h = self.correct(led, reading)
            else:
                hist[led] = [v2, v1, h]
            a, b, hh = v1 / 512.0, v2 / 512.0, h / 512.0
            den_lo, den_up = 1.0 - a * tl, 1.0 - b * tu
            if den_lo <= 0.0 or den_up <= 0.0:
                continue
            tlo = (a + tl) / den_lo
            diff = tlo - (b + tu) / den_up
            if diff <= 1e-9:
                continue
            R = D / diff
            c = 1.0 / math.sqrt(1.0 + hh * hh)
            leds.append(led)
            pts.append((2.0 * D - R * c, R * hh * c, R * tlo - 0.5 * D))
        return leds, pts

    def check_leds(self, leds: list[int], pts: list[tuple[float, float, float]]) -> list[int]:
        """Indices (into ``leds``) that survive the section 4.3 pairwise-distance check."""
        n = len(leds)
        if n < 3:
            return list(range(n))
        bad = [0] * n
        ref = self._ref_dist
        tol = self.distance_tol
        for i in range(n):
            for j in range(i + 1, n):
                d = math.dist(pts[i], pts[j])
                r = ref[leds[i]][leds[j]]
                if r <= 0.0 or abs(d - r) > tol * r:
                    bad[i] += 1
                    bad[j] += 1
        return [i for i in range(n) if bad[i] < n - 1]

    def decode(self, report: bytes | bytearray | Sequence[int], t: float) -> GloveFrame:
        """One frame at time ``t`` (s) from a 24-byte report. Raises :class:`ReportError`."""
        raw = decode_report(report)
        return self.decode_raw(raw, t)

    def decode_raw(self, raw: RawReport, t: float) -> GloveFrame:
        """:meth:`decode` from already unpacked fields."""
        self.n_reports += 1
        leds, pts = self.led_points(raw)
        keep = self.check_leds(leds, pts)
        mask = 0
        for i in keep:
            mask |= 1 << leds[i]
        tracked = len(keep) >= 3 and bool(self.geometry.fit_ok[mask])
        if tracked:
            P = [pts[i] for i in keep]
            Q = [self._ref[leds[i]] for i in keep]
            fit = fit_pose_one(P, Q)
            if fit is None:  # degenerate: let numpy's eigensolver decide
                pos, quat = fit_pose(np.array(P), np.array(Q))
            else:
                pos, quat = np.array(fit[0]), np.array(fit[1])
            pos.setflags(write=False)
            quat.setflags(write=False)
            self._pos, self._quat = pos, quat
            self.n_tracked += 1
        fr = raw.flex_raw
        flex = [min(1.0, max(0.0, (v - lo) * k)) for v, (lo, k) in zip(fr, self._cal, strict=True)]
        return GloveFrame.trusted(
            float(t),
            np.array(fr, dtype=np.int32),
            np.array(flex),
            self._pos,
            self._quat,
            tracked,
            raw.buttons,
        )


def decode_one(report: bytes, geometry: P5Geometry | None = None) -> GloveFrame:
    """Decode a single report with a fresh decoder (no history), at ``t = 0``."""
    return P5Decoder(geometry).decode(report, 0.0)


__all__ = [
    "EMPTY_LED",
    "REPORT_ID",
    "REPORT_LEN",
    "P5Decoder",
    "P5Geometry",
    "RawReport",
    "decode_one",
    "decode_report",
    "decode_reports",
    "encode_report",
    "pack_report",
]



def decode_reports(
    reports: ArrayLike, t: ArrayLike | None = None, *, decoder: P5Decoder | None = None
) -> dict[str, np.ndarray]:
    """Batch decode of ``(N, 24)`` uint8 reports (see :mod:`simglove.glove.p5_batch`): the take
    arrays, identical (to float rounding) to decoding each report with ``decoder`` in order."""
    from simglove.glove.p5_batch import decode_batch

    return decode_batch(decoder if decoder is not None else P5Decoder(), reports, t)
