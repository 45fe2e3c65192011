"""P5 tower geometry: feature reports 6 and 0x0C, LED triangulation and the rigid pose fit.

Pure maths, no hidapi. Section numbers refer to the protocol notes (``p5-protocol.md``).

Frames. libp5glove's frame ("lib") has Y up and Z away from the tower, origin midway between the two
sensor heads and ``2 D`` in front of the tower (D = head separation, about 0.2 m). simglove's take
frame (glossary) is ``take = (-z_lib, -x_lib, y_lib)``, as in the ROS node: X toward the tower, Y to
the user's left, Z up. So the tower's axis is the vertical line ``X = 2 D, Y = 0`` and the heads
sit at ``Z = -D/2`` (lower) and ``Z = +D/2`` (upper).

Triangulation (4.2, libp5glove 0.3 model): ``a_lo = atan(v1/512) + theta_lo``,
``a_up = atan(v2/512) + theta_up``, ``a_h = atan(h/512)``; ``R = D / (tan a_lo - tan a_up)`` is the
horizontal distance from the tower axis; ``X = 2D - R cos a_h``, ``Y = R sin a_h``,
``Z = R tan a_lo - D/2``. **Approximate**: this cylindrical model ignores lens distortion and the
horizontal head correction of feature 6 (libp5glove ignores it too); positions are self-consistent
(encode/decode invert each other) but their absolute accuracy against the real tower is unknown.

Pose (:mod:`simglove.glove.p5_fit`): the wrist pose ``(p, q)`` places the glove's reference LEDs
``Q_i`` (feature 0x0C, glove frame with take axes) at ``P_i = p + R(q) Q_i``. It is fitted by least
squares over *all* matched LEDs (Horn's quaternion form of the Kabsch fit), which recovers all
three rotational degrees of freedom; libp5glove aligns one plane normal of three LEDs, which loses
the twist about that normal (4.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from simglove.errors import ReportError

#: Captured GET 6 (tower calibration) and GET 0x0C (glove type, reference LEDs), section 6.
DEFAULT_FEATURE6 = bytes.fromhex("06 ed ed b3 1d 4f")
DEFAULT_FEATURE12 = bytes.fromhex(
    "0c 00 ff 01 00 0c 00 ad ff 0d ff e5 ff e4 ff 50 00 1e ff cf ff dc 00 66 ff f6 00 a9 ff ef "
    "ff a5 00 cc 00 03 00 d6 fe ea ff c1 00 9b 00 c6 ff b8 00 d9 "
    "00 00 00 00 00 00 00 00 00 00 00 00"
)
FEATURE6_LEN = 6
FEATURE12_LEN = 62
N_LEDS = 8
#: Type-0 glove base angles of the vertical readings (4.1), degrees.
BASE_LOWER_DEG = 17.0
BASE_UPPER_DEG = -10.0
_HUNDREDTH_INCH = 0.000254  # metres
_TENTH_INCH = 0.00254  # metres
#: Smallest second principal spread (m) of an LED subset for its orientation fit to count.
MIN_SPREAD_M = 0.003


@dataclass(frozen=True)
class TowerCalibration:
    """Feature 6 decoded: head corrections in degrees, head separation in metres."""

    lower_v_deg: float
    lower_h_deg: float
    upper_v_deg: float
    upper_h_deg: float
    separation_m: float


def as_bytes(data: ArrayLike | bytes) -> bytes:
    """Bytes from ``bytes``/``bytearray`` or a list of ints (what hidapi returns)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    return bytes(bytearray(np.asarray(data, dtype=np.uint8).tolist()))


def parse_feature6(data: ArrayLike) -> TowerCalibration:
    """Decode feature 6: bytes 1..4 signed 1/32 degree, byte 5 D in tenths of an inch."""
    b = as_bytes(data)
    if len(b) < FEATURE6_LEN or b[0] != 6:
        raise ReportError(f"feature 6 must be {FEATURE6_LEN} bytes starting 06, got {b.hex(' ')}")
    corr = [(v - 256 if v > 127 else v) / 32.0 for v in b[1:5]]
    if b[5] == 0:
        raise ReportError("feature 6 gives a zero head separation (byte 5)")
    return TowerCalibration(corr[0], corr[1], corr[2], corr[3], b[5] * _TENTH_INCH)


def parse_feature12(data: ArrayLike) -> tuple[int, NDArray[np.int16]]:
    """Decode feature 0x0C: ``(glove_type, (10, 3) raw LED x, y, z in 1/100 inch)``."""
    b = as_bytes(data)
    if len(b) < FEATURE12_LEN or b[0] != 0x0C:
        raise ReportError(
            f"feature 0x0C must be {FEATURE12_LEN} bytes starting 0c, got {len(b)} bytes "
            f"starting {b[:1].hex()}"
        )
    raw = np.frombuffer(b[2:FEATURE12_LEN], dtype=">i2").reshape(10, 3).astype(np.int16)
    return b[1], raw


def leds_lib_m(raw: NDArray[np.int16]) -> NDArray[np.float64]:
    """libp5glove's LED positions: metres, x negated (section 4.1)."""
    m = raw.astype(np.float64) * _HUNDREDTH_INCH
    m[:, 0] *= -1.0
    return m


def lib_to_take(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 3)`` libp5glove axes to take axes: ``(-z, -x, y)``."""
    return np.stack([-v[..., 2], -v[..., 0], v[..., 1]], axis=-1)


@dataclass(frozen=True, eq=False)
class P5Geometry:
    """What the decoder needs to know about one tower and glove.

    Attributes:
        separation: head separation D, metres.
        theta_lo, theta_up: vertical base angles of the lower / upper head, radians.
        leds: ``(8, 3)`` reference LED positions, metres, glove frame with take axes.
        glove_type: byte 1 of feature 0x0C (only type 0 is known).
    """

    separation: float
    theta_lo: float
    theta_up: float
    leds: NDArray[np.float64]
    glove_type: int = 0
    ref_dist: NDArray[np.float64] = field(init=False, repr=False)
    fit_ok: NDArray[np.bool_] = field(init=False, repr=False)
    tan_lo: float = field(init=False, repr=False)
    tan_up: float = field(init=False, repr=False)
    leds_list: list[list[float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        leds = np.array(self.leds, dtype=np.float64).reshape(N_LEDS, 3)
        leds.setflags(write=False)
        object.__setattr__(self, "leds", leds)
        dist = np.linalg.norm(leds[:, None] - leds[None], axis=-1)
        dist.setflags(write=False)
        object.__setattr__(self, "ref_dist", dist)
        ok = np.zeros(1 << N_LEDS, dtype=bool)  # per LED bit mask: is the subset well spread?
        for mask in range(1 << N_LEDS):
            idx = [i for i in range(N_LEDS) if mask >> i & 1]
            if len(idx) >= 3:
                c = leds[idx] - leds[idx].mean(axis=0)
                ok[mask] = np.linalg.svd(c, compute_uv=False)[1] >= MIN_SPREAD_M
        ok.setflags(write=False)
        object.__setattr__(self, "fit_ok", ok)
        object.__setattr__(self, "tan_lo", math.tan(self.theta_lo))
        object.__setattr__(self, "tan_up", math.tan(self.theta_up))
        object.__setattr__(self, "leds_list", leds.tolist())

    def same_as(self, other: P5Geometry) -> bool:
        """Whether ``other`` describes the same tower and glove (equal values, not identity)."""
        return (
            self.separation == other.separation
            and self.theta_lo == other.theta_lo
            and self.theta_up == other.theta_up
            and self.glove_type == other.glove_type
            and bool(np.array_equal(self.leds, other.leds))
        )

    @classmethod
    def from_features(cls, feature6: ArrayLike, feature12: ArrayLike) -> P5Geometry:
        """Geometry from the bytes of GET 6 and GET 0x0C (report ID in byte 0)."""
        cal = parse_feature6(feature6)
        glove_type, raw = parse_feature12(feature12)
        if glove_type != 0:
            raise ReportError(
                f"glove type {glove_type} (feature 0x0C byte 1) is unknown; supported: 0"
            )
        return cls(
            separation=cal.separation_m,
            theta_lo=math.radians(BASE_LOWER_DEG + cal.lower_v_deg),
            theta_up=math.radians(BASE_UPPER_DEG + cal.upper_v_deg),
            leds=lib_to_take(leds_lib_m(raw))[:N_LEDS],
            glove_type=glove_type,
        )

    @classmethod
    def default(cls) -> P5Geometry:
        """The geometry of the captured glove (section 6 vectors)."""
        return _DEFAULT

    # -- one LED <-> readings -------------------------------------------------------------------
    def triangulate(self, readings: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """``(..., 3)`` readings ``(v2, v1, h)`` (overflow-corrected) -> take points, valid."""
        r = np.asarray(readings, dtype=np.float64) / 512.0
        b, a, h = r[..., 0], r[..., 1], r[..., 2]
        den_lo = 1.0 - a * self.tan_lo
        den_up = 1.0 - b * self.tan_up
        with np.errstate(divide="ignore", invalid="ignore"):
            tlo = (a + self.tan_lo) / den_lo
            tup = (b + self.tan_up) / den_up
            diff = tlo - tup
            R = self.separation / diff
        c = 1.0 / np.sqrt(1.0 + h * h)
        D = self.separation
        pts = np.stack([2.0 * D - R * c, R * h * c, R * tlo - 0.5 * D], axis=-1)
        valid = (den_lo > 0.0) & (den_up > 0.0) & (diff > 1e-9)
        return np.where(valid[..., None], pts, 0.0), valid

    def project(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Inverse of :meth:`triangulate`: take-frame points -> float readings ``(v2, v1, h)``."""
        p = np.asarray(points, dtype=np.float64)
        D = self.separation
        dx = 2.0 * D - p[..., 0]
        valid = dx > 1e-6
        dx = np.where(valid, dx, 1.0)
        R = np.hypot(dx, p[..., 1])
        tlo = (p[..., 2] + 0.5 * D) / R
        tup = (p[..., 2] - 0.5 * D) / R
        den_lo = 1.0 + tlo * self.tan_lo
        den_up = 1.0 + tup * self.tan_up
        valid &= (den_lo > 0.0) & (den_up > 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            v1 = 512.0 * (tlo - self.tan_lo) / den_lo
            v2 = 512.0 * (tup - self.tan_up) / den_up
        out = np.stack([v2, v1, 512.0 * p[..., 1] / dx], axis=-1)
        return np.where(valid[..., None], out, 0.0), valid


_DEFAULT = P5Geometry.from_features(DEFAULT_FEATURE6, DEFAULT_FEATURE12)
