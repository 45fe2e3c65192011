"""P5 report codec: the protocol notes' test vectors (section 6), encoder round trips, checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.errors import ReportError, ValidationError
from simglove.glove.p5_codec import (
    P5Decoder,
    decode_one,
    decode_report,
    decode_reports,
    encode_report,
    pack_report,
)
from simglove.glove.p5_fit import fit_pose, fit_pose_one
from simglove.glove.p5_geometry import (
    DEFAULT_FEATURE6,
    DEFAULT_FEATURE12,
    P5Geometry,
    leds_lib_m,
    parse_feature6,
    parse_feature12,
)
from simglove.motion.rotations import axis_angle_quat, quat_conj, quat_mul, quat_rotate

VECTOR = bytes.fromhex("01 29 47 a8 fc 53 0f f1 93 ce 7f e0 00 00 01 00 00 00 00 00 00 00 00 00")
#: Working volume (docs/glove.md): |x|, |y|, |z| <= 0.15 m around the origin, rotation <= 40 deg.
BOX, MAX_DEG = 0.15, 40.0
#: Round-trip bounds in that volume with at most 2 LEDs hidden (measured maxima 2.4-7 mm, 5-9 deg).
POS_TOL_M, ANG_TOL_DEG = 0.010, 12.0


def angle_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    dq = quat_mul(q1, quat_conj(q2))
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(dq[0])))))


# -- section 6 vectors ---------------------------------------------------------------------------
def test_constructed_vector_decodes_as_the_notes_say() -> None:
    r = decode_report(VECTOR)
    assert r.bends == (10, 20, 30, 40, 63)  # index, middle, ring, pinky, thumb
    assert r.flex_raw == (63, 10, 20, 30, 40)  # thumb first
    assert r.buttons == 5
    assert r.leds == (3, 0, 15, 15)
    assert r.readings[0] == (100, -50, 511)
    assert r.readings[1] == (-512, 0, 1)
    assert r.visible == [0, 1]


def test_constructed_vector_byte_view() -> None:
    b = VECTOR
    assert (b[1] >> 2, (b[1] & 3) << 4 | b[2] >> 4, (b[2] & 15) << 2 | b[3] >> 6) == (10, 20, 30)
    assert (b[3] & 63, b[4] >> 2, b[5] >> 4) == (40, 63, 5)


def test_pack_inverts_decode() -> None:
    r = decode_report(VECTOR)
    assert pack_report(r.bends, r.buttons, r.leds, r.readings) == VECTOR


def test_feature6_vector() -> None:
    cal = parse_feature6(DEFAULT_FEATURE6)
    assert cal.lower_v_deg == pytest.approx(-19 / 32)
    assert cal.lower_h_deg == pytest.approx(-19 / 32)
    assert cal.upper_v_deg == pytest.approx(-77 / 32)
    assert cal.upper_h_deg == pytest.approx(29 / 32)
    assert cal.separation_m == pytest.approx(0.20066, abs=1e-6)
    g = P5Geometry.from_features(DEFAULT_FEATURE6, DEFAULT_FEATURE12)
    assert math.degrees(g.theta_lo) == pytest.approx(16.40625)
    assert math.degrees(g.theta_up) == pytest.approx(-12.40625)


def test_feature12_vector() -> None:
    gtype, raw = parse_feature12(DEFAULT_FEATURE12)
    assert gtype == 0
    expected = [(-255, 12, 173), (-243, -27, -28), (-176, 30, -49), (-36, 102, -10),
                (169, -17, -91), (204, 3, 214), (-278, -63, 155), (198, -72, 217)]
    assert raw[:8].tolist() == [list(e) for e in expected]
    assert not raw[8:].any()
    assert leds_lib_m(raw)[0] == pytest.approx([0.0648, 0.0030, 0.0439], abs=5e-5)
    # take frame = (-z, -x, y) of libp5glove's frame
    g = P5Geometry.default()
    assert g.leds[0] == pytest.approx([-0.0439, -0.0648, 0.0030], abs=5e-5)


def test_bad_features_raise() -> None:
    with pytest.raises(ReportError, match="feature 6"):
        parse_feature6(b"\x06\x00")
    with pytest.raises(ReportError, match="0x0C"):
        parse_feature12(b"\x0c" + bytes(10))
    with pytest.raises(ReportError, match="glove type 3"):
        P5Geometry.from_features(DEFAULT_FEATURE6, b"\x0c\x03" + DEFAULT_FEATURE12[2:])


@pytest.mark.parametrize(
    "report, match",
    [(VECTOR[:23], "24 bytes"), (VECTOR + b"\0", "24 bytes"), (b"\x02" + VECTOR[1:], "ID")],
)
def test_malformed_reports_raise(report: bytes, match: str) -> None:
    with pytest.raises(ReportError, match=match):
        decode_report(report)
    with pytest.raises(ReportError):
        P5Decoder().decode(report, 0.0)


def test_empty_slot_is_any_number_with_bit3() -> None:
    rep = pack_report([1, 2, 3, 4, 5], 0, [9, 12, 8, 15], [(1, 2, 3)] * 4)
    f = decode_one(rep)
    assert decode_report(rep).visible == []
    assert not f.tracked
    assert f.wrist_quat.tolist() == [1.0, 0.0, 0.0, 0.0]


def test_flex_uses_calibration_and_clips() -> None:
    cal = np.array([[10, 50], [0, 63], [63, 0], [20, 30], [0, 10]])
    rep = pack_report([63, 0, 25, 40, 30], 0, [], [])  # index, middle, ring, pinky, thumb
    f = P5Decoder(calibration=cal).decode(rep, 1.5)
    assert f.t == 1.5
    assert f.flex_raw.tolist() == [30, 63, 0, 25, 40]
    assert f.flex == pytest.approx([0.5, 1.0, 1.0, 0.5, 1.0])


# -- triangulation and fit -----------------------------------------------------------------------
def test_project_triangulate_inverse() -> None:
    g = P5Geometry.default()
    pts = np.random.default_rng(0).uniform(-0.25, 0.25, (200, 3))
    r, ok = g.project(pts)
    back, ok2 = g.triangulate(r)
    assert ok.all() and ok2.all()
    np.testing.assert_allclose(back, pts, atol=1e-12)


def _notes_triangulation(v2: float, v1: float, h: float, D: float, theta_lo: float,
                         theta_up: float) -> tuple[float, float, float] | None:
    """Protocol notes 4.2, libp5glove 0.3, written out independently: the point in libp5glove's
    frame (metres), then the take frame ``(-z, -x, y)`` (glossary; p5_geometry's docstring)."""
    a_lo = math.atan(v1 / 512.0) + theta_lo
    a_up = math.atan(v2 / 512.0) + theta_up
    a_h = math.atan(h / 512.0)
    if not (abs(a_lo) < math.pi / 2 and abs(a_up) < math.pi / 2):
        return None
    den = math.tan(a_lo) - math.tan(a_up)
    if den <= 1e-9:
        return None
    R = D / den
    x = -R * math.sin(a_h)
    y = R * math.tan(a_lo) - D / 2.0
    z = R * math.cos(a_h) - 2.0 * D
    return (-z, -x, y)


@pytest.mark.parametrize("feature6", [DEFAULT_FEATURE6, bytes.fromhex("06 00 00 00 00 50"),
                                      bytes.fromhex("06 40 c0 7f 80 60")])
def test_triangulation_matches_the_notes_formula(feature6: bytes) -> None:
    """The decoder's triangulation (vectorised and per report) against an independent transcription
    of the notes' section 4.2 formula, over the whole 10-bit range and several towers."""
    g = P5Geometry.from_features(feature6, DEFAULT_FEATURE12)
    cal = parse_feature6(feature6)
    D = cal.separation_m
    theta_lo = math.radians(17.0 + cal.lower_v_deg)  # 4.1: type-0 base angles + feature 6
    theta_up = math.radians(-10.0 + cal.upper_v_deg)
    assert g.separation == pytest.approx(D) and g.theta_lo == pytest.approx(theta_lo)
    rng = np.random.default_rng(2)
    readings = np.concatenate([rng.integers(-512, 512, (3000, 3)),
                               np.array([[0, 0, 0], [511, -512, 511], [-512, 511, -512], [100, -50, 511]])])
    pts, ok = g.triangulate(readings)
    n_valid = 0
    for r, p, valid in zip(readings.tolist(), pts, ok, strict=True):
        want = _notes_triangulation(*r, D, theta_lo, theta_up)
        assert valid == (want is not None), r
        if want is not None:
            n_valid += 1
            np.testing.assert_allclose(p, want, rtol=1e-9, atol=1e-9, err_msg=str(r))
    assert n_valid > 2000
    # the per-report decoder path gives the same points (one LED per slot)
    dec = P5Decoder(g)
    for r in readings[:200].tolist():
        want = _notes_triangulation(*r, D, theta_lo, theta_up)
        leds, got = dec.led_points(decode_report(pack_report([0] * 5, 0, [0], [r])))
        if want is None:
            assert leds == []
        else:
            np.testing.assert_allclose(got[0], want, rtol=1e-9, atol=1e-9)
        dec.forget_readings()


def test_fit_pose_scalar_matches_eigensolver() -> None:
    rng = np.random.default_rng(1)
    g = P5Geometry.default()
    for _ in range(200):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q)
        idx = rng.choice(8, int(rng.integers(3, 6)), replace=False)
        noise = rng.normal(size=(len(idx), 3)) * 1e-3
        P = rng.normal(size=3) * 0.1 + quat_rotate(q, g.leds[idx]) + noise
        p1, q1 = fit_pose_one(P.tolist(), g.leds[idx].tolist())  # type: ignore[misc]
        p2, q2 = fit_pose(P, g.leds[idx])
        np.testing.assert_allclose(p1, p2, atol=1e-9)
        np.testing.assert_allclose(q1, q2, atol=1e-9)


# -- encoder / decoder round trips ---------------------------------------------------------------
def test_encode_identity_pose() -> None:
    rep = encode_report([1, 2, 3, 4, 5], [0.0, 0.0, 0.0], [1.0, 0, 0, 0], buttons=6)
    r = decode_report(rep)
    assert len(rep) == 24 and rep[0] == 1
    assert r.bends == (2, 3, 4, 5, 1) and r.buttons == 6
    assert len(r.visible) == 4
    f = decode_one(rep)
    assert f.tracked and f.buttons == 6
    assert np.linalg.norm(f.wrist_pos) < 0.003
    assert angle_deg(f.wrist_quat, np.array([1.0, 0, 0, 0])) < 3.0


def test_encode_rejects_bad_input() -> None:
    with pytest.raises(ValidationError, match=r"0\.\.63"):
        encode_report([64, 0, 0, 0, 0], [0, 0, 0], [1, 0, 0, 0])
    with pytest.raises(ValidationError, match="unit"):
        encode_report([0] * 5, [0, 0, 0], [2, 0, 0, 0])
    with pytest.raises(ValidationError):
        encode_report([0] * 5, [np.nan, 0, 0], [1, 0, 0, 0])
    with pytest.raises(ValidationError, match="buttons"):
        encode_report([0] * 5, [0, 0, 0], [1, 0, 0, 0], buttons=16)


def frames_in_volume() -> st.SearchStrategy:
    coord = st.floats(-BOX, BOX, allow_nan=False)
    axis = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(
        lambda a: np.linalg.norm(a) > 0.1
    )
    return st.tuples(
        st.lists(st.integers(0, 63), min_size=5, max_size=5),
        st.tuples(coord, coord, coord),
        axis,
        st.floats(0.0, math.radians(MAX_DEG)),
        st.integers(0, 15),
        st.lists(st.integers(0, 7), max_size=2, unique=True),
    )


@settings(max_examples=300, deadline=None)
@given(frames_in_volume())
def test_round_trip_property(frame: tuple) -> None:
    flex_raw, pos, axis, angle, buttons, hidden = frame
    q = axis_angle_quat(np.array(axis) / np.linalg.norm(axis), angle)
    rep = encode_report(flex_raw, pos, q, buttons, hidden_leds=hidden)
    f = P5Decoder().decode(rep, 0.0)
    assert f.flex_raw.tolist() == flex_raw
    assert f.buttons == buttons
    assert f.tracked
    assert set(decode_report(rep).leds).isdisjoint(hidden)
    assert np.linalg.norm(f.wrist_pos - np.array(pos)) <= POS_TOL_M
    assert angle_deg(f.wrist_quat, q) <= ANG_TOL_DEG


def test_round_trip_error_statistics() -> None:
    """All 8 LEDs visible: measured error in the volume (documented in docs/glove.md)."""
    rng = np.random.default_rng(7)
    perr, aerr = [], []
    for _ in range(400):
        pos = rng.uniform(-BOX, BOX, 3)
        ax = rng.normal(size=3)
        q = axis_angle_quat(ax / np.linalg.norm(ax), math.radians(MAX_DEG) * rng.uniform())
        f = decode_one(encode_report([0] * 5, pos, q))
        assert f.tracked
        perr.append(np.linalg.norm(f.wrist_pos - pos))
        aerr.append(angle_deg(f.wrist_quat, q))
    assert max(perr) < 0.004 and np.mean(perr) < 0.001
    assert max(aerr) < 7.0 and np.mean(aerr) < 1.5


def test_hidden_leds_untracked_below_three() -> None:
    rep = encode_report([0] * 5, [0, 0, 0], [1, 0, 0, 0], hidden_leds=[0, 1, 2, 3, 4, 5])
    assert len(decode_report(rep).visible) == 2
    dec = P5Decoder()
    good = dec.decode(encode_report([0] * 5, [0.05, 0, 0], [1, 0, 0, 0]), 0.0)
    held = dec.decode(rep, 0.1)
    assert good.tracked and not held.tracked
    np.testing.assert_array_equal(held.wrist_pos, good.wrist_pos)
    np.testing.assert_array_equal(held.wrist_quat, good.wrist_quat)


def test_spurious_led_is_dropped() -> None:
    rep = encode_report([0] * 5, [0.02, 0.01, 0.0], [1, 0, 0, 0])
    r = decode_report(rep)
    readings = list(r.readings)
    readings[2] = (readings[2][0] + 150, readings[2][1] - 120, readings[2][2] + 200)
    bad = pack_report(r.bends, r.buttons, r.leds, readings)
    dec = P5Decoder()
    leds, pts = dec.led_points(decode_report(bad))
    assert dec.check_leds(leds, pts) == [0, 1, 3]
    f = P5Decoder().decode(bad, 0.0)
    assert f.tracked and np.linalg.norm(f.wrist_pos - [0.02, 0.01, 0.0]) < 0.01


def test_overflow_correction_follows_a_moving_led() -> None:
    """Readings beyond +-512 wrap in 10 bits; the decoder unwraps them against the last value."""
    g = P5Geometry.default()
    dec = P5Decoder()
    # walk towards the tower's side until the horizontal reading passes 512 (wraps)
    for y in np.linspace(0.10, 0.30, 30):
        pos = np.array([0.15, y, 0.0])
        r, _ = g.project(pos + g.leds)
        rep = encode_report([0] * 5, pos, [1, 0, 0, 0])
        f = dec.decode(rep, float(y))
        if np.abs(r[decode_report(rep).leds[0]]).max() > 512:
            assert f.tracked and np.linalg.norm(f.wrist_pos - pos) < 0.01
    assert np.abs(g.project(np.array([0.15, 0.30, 0.0]) + g.leds)[0]).max() > 512
    # a fresh decoder, without the history, cannot unwrap the same report
    assert not np.allclose(decode_one(rep).wrist_pos, pos, atol=0.01)


def test_batch_decode_matches_sequential() -> None:
    rng = np.random.default_rng(3)
    reps = []
    for i in range(300):
        pos = rng.uniform(-BOX, BOX, 3)
        ax = rng.normal(size=3)
        q = axis_angle_quat(ax / np.linalg.norm(ax), math.radians(MAX_DEG) * rng.uniform())
        hidden = rng.choice(8, int(rng.integers(0, 7)), replace=False)
        reps.append(encode_report(rng.integers(0, 64, 5), pos, q, i % 16, hidden_leds=hidden))
    arr = np.frombuffer(b"".join(reps), dtype=np.uint8).reshape(-1, 24)
    t = np.arange(len(reps)) / 60.0
    seq_dec, batch_dec = P5Decoder(), P5Decoder()
    frames = [seq_dec.decode(r, ti) for r, ti in zip(reps, t, strict=True)]
    half = len(reps) // 2  # two batches: the decoder state carries over
    a = decode_reports(arr[:half], t[:half], decoder=batch_dec)
    b = decode_reports(arr[half:], t[half:], decoder=batch_dec)
    for key in ("flex_raw", "flex", "wrist_pos", "wrist_quat", "tracked", "buttons"):
        got = np.concatenate([a[key], b[key]])
        want = np.array([getattr(f, key) for f in frames])
        np.testing.assert_allclose(got.astype(float), want.astype(float), atol=1e-9, err_msg=key)
    assert 0 < seq_dec.n_tracked == batch_dec.n_tracked < len(reps)
    assert seq_dec.prev == batch_dec.prev


def test_batch_rejects_wrong_ids() -> None:
    arr = np.frombuffer(VECTOR * 3, dtype=np.uint8).reshape(3, 24).copy()
    arr[1, 0] = 3
    with pytest.raises(ReportError, match="report 1"):
        decode_reports(arr)
