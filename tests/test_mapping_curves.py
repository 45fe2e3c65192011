"""simglove.mapping.curves: mapping-curve fits, Eq. (1) rescaling, the online PhaseTracker."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simglove.errors import MappingError
from simglove.mapping.blend import SWITCH_BLEND_S, SWITCH_SHED_RAD_S, switch_inv
from simglove.mapping.curves import (
    TABLE_SIZE,
    MappingCurve,
    RescaledCurve,
    fit_mapping_curve,
    rescale_curve,
)
from simglove.mapping.online import ELAPSED_MAX, PhaseTracker
from simglove.mapping.residual import residual_at, residual_table

COUNT = 1.0 / 63.0
LIMITS = (-0.1, 2.6)


def quantised_pairs(f: Callable[[np.ndarray], np.ndarray], n: int = 3000, seed: int = 0,
                    noise: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.round(rng.uniform(0.2, 0.8, n) / COUNT) * COUNT  # many repeated x values
    return x, f(x) + rng.normal(0.0, noise, n)


def linear(x0: float, x1: float, y0: float, y1: float,
           limits: tuple[float, float] = LIMITS) -> MappingCurve:
    """The exact line through (x0, y0), (x1, y1) as a degree-1 B-spline."""
    return MappingCurve(np.array([x0, x0, x1, x1]), np.array([y0, y1]), 1, (x0, x1),
                        (min(y0, y1), max(y0, y1)), limits)


def parabola() -> MappingCurve:
    """f(x) = x^2 on [0, 1] (Bernstein coefficients 0, 0, 1)."""
    return MappingCurve(np.array([0, 0, 0, 1, 1, 1.0]), np.array([0, 0, 1.0]), 2, (0, 1), (0, 1),
                        (-1.0, 3.0))


# --- fitting ------------------------------------------------------------------------------------


def test_fit_recovers_a_known_monotone_function() -> None:
    def f(x: np.ndarray) -> np.ndarray:
        return 0.1 + 1.2 * (x - 0.2) ** 1.5 + 0.1 * np.sin(4 * x)

    x, y = quantised_pairs(f)
    c = fit_mapping_curve(x, y, direction="rising", y_limits=LIMITS)
    xs = np.linspace(*c.domain, 500)
    assert np.max(np.abs(c(xs) - f(xs))) < 0.01  # 0.6 deg against 0.01 rad noise
    assert c.domain == (x.min(), x.max()) and c.degree == 3 and c.direction == "rising"
    assert c.range == pytest.approx((f(xs).min(), f(xs).max()), abs=0.01)
    assert np.all(np.diff(c.mean_x) > 0) and c.mean_x.size == np.unique(x).size


def test_fit_is_single_valued_for_a_hysteresis_loop_and_repeated_x() -> None:
    t = np.linspace(0, 2 * np.pi, 800)
    x = np.round((0.5 + 0.3 * np.sin(t)) / COUNT) * COUNT
    y = 1.0 + 0.6 * np.sin(t - 0.6)  # an ellipse: two y for every x
    c = fit_mapping_curve(x, y, direction="falling", y_limits=LIMITS)
    assert np.all(np.diff(c.mean_x) > 0)  # one mean point per quantisation level
    xs = np.linspace(*c.domain, 200)
    assert np.all(np.isfinite(c(xs)))
    levels = np.unique(x)
    assert levels.size == c.mean_x.size
    lo = np.array([y[x == v].min() for v in levels])
    hi = np.array([y[x == v].max() for v in levels])
    assert np.all((c(levels) > lo - 0.05) & (c(levels) < hi + 0.05))  # through the middle


def test_fit_respects_limits_and_many_bins() -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(0.0, 1.0, 2000)  # continuous x: equal-width bins
    y = 3.0 * x - 0.5  # leaves the limits at both ends
    c = fit_mapping_curve(x, y, direction="rising", y_limits=(0.0, 2.0), n_bins=30)
    v = c(np.linspace(-0.5, 1.5, 1001))
    assert v.min() >= 0.0 and v.max() <= 2.0 and c.range == (0.0, 2.0)
    assert c.mean_x.size == 30


def test_lookup_table_matches_the_spline_to_1e4_rad() -> None:
    x, y = quantised_pairs(lambda u: 0.3 + 2.0 * np.tanh(12 * (u - 0.5)), noise=0.0)
    c = fit_mapping_curve(x, y, direction="rising", y_limits=(-5.0, 5.0), n_knots=10)
    xs = np.linspace(*c.domain, 20 * TABLE_SIZE + 3)  # between the table's nodes too
    assert np.max(np.abs(c(xs) - c.spline(xs))) < 1e-4
    assert isinstance(c(0.5), float) and c(0.5) == pytest.approx(float(c(np.array([0.5]))[0]))
    assert c(-3.0) == c(c.domain[0]) and c(7) == c(c.domain[1])  # held outside the domain
    assert math.isnan(c(float("nan")))


def test_curve_json_round_trip_and_validation() -> None:
    x, y = quantised_pairs(lambda u: 0.5 + u)
    c = fit_mapping_curve(x, y, direction="falling", y_limits=LIMITS)
    d = json.loads(json.dumps(c.to_dict()))
    c2 = MappingCurve.from_dict(d)
    xs = np.linspace(0, 1, 77)
    np.testing.assert_array_equal(c2(xs), c(xs))
    assert c2.direction == "falling" and c2.limits == c.limits and c2.range == c.range
    for key in ("knots", "degree", "mean_path"):
        with pytest.raises(MappingError, match=f"missing key '{key}'"):
            MappingCurve.from_dict({k: v for k, v in d.items() if k != key})
    with pytest.raises(MappingError, match="'colour'"):
        MappingCurve.from_dict({**d, "colour": 1})
    bad = {"knots": [0, 1], "coefficients": "abc", "degree": 9, "domain": [1, 0],
           "range": [5, 6], "direction": "up", "phase_residual": [0.1]}
    for key, value in bad.items():
        with pytest.raises(MappingError, match=key):
            MappingCurve.from_dict({**d, key: value})


def test_phase_residual_round_trips_and_is_optional() -> None:
    x, y = quantised_pairs(lambda u: 0.5 + u)
    c = fit_mapping_curve(x, y, direction="rising", y_limits=LIMITS)
    assert c.phase_residual.size == 0 and residual_table(c) is None  # nothing to add
    r = np.linspace(-0.2, 0.3, 36)
    cr = MappingCurve.from_dict(json.loads(json.dumps({**c.to_dict(), "phase_residual": r.tolist()})))
    np.testing.assert_array_equal(cr.phase_residual, r)
    d = cr.to_dict()
    del d["phase_residual"]  # a file written before the residual: loads, with none
    assert MappingCurve.from_dict(d).phase_residual.size == 0


def test_residual_lookup_is_linear_between_bin_centres_and_held_outside() -> None:
    x, y = quantised_pairs(lambda u: 0.5 + u)
    r = np.array([0.0, 0.3, -0.3, 0.1])
    tab = residual_table(replace(fit_mapping_curve(x, y, direction="rising", y_limits=LIMITS),
                                  phase_residual=r))
    assert tab is not None
    w = ELAPSED_MAX / r.size  # bin width in elapsed
    for i, v in enumerate(r):
        assert residual_at(tab, (i + 0.5) * w) == pytest.approx(v, abs=1e-15)
    assert residual_at(tab, 1.0 * w) == pytest.approx(0.15)  # halfway between centres 0 and 1
    assert residual_at(tab, 0.0) == r[0] and residual_at(tab, 9.0) == r[-1]


def test_a_large_switch_offset_is_shed_no_faster_than_the_limit() -> None:
    assert switch_inv(0.0) == switch_inv(0.1) == pytest.approx(1.0 / SWITCH_BLEND_S)
    big = 0.8  # rad: decays over |offset| / SWITCH_SHED_RAD_S
    assert 1.0 / switch_inv(big) == pytest.approx(big / SWITCH_SHED_RAD_S)
    assert 1.0 / switch_inv(-big) == pytest.approx(big / SWITCH_SHED_RAD_S)
    # The quadratic decay's first frame at 60 Hz sheds at most 2 * SHED / 60 rad of any offset.
    for d in (0.05, 0.3, 0.8, 1.5):
        om = 1.0 - switch_inv(d) / 60.0
        assert d * (1.0 - om * om) <= 2.0 * SWITCH_SHED_RAD_S / 60.0 + 1e-12


def test_fit_errors() -> None:
    with pytest.raises(MappingError, match="did not move"):
        fit_mapping_curve(np.full(10, 0.4), np.arange(10.0), direction="rising", y_limits=LIMITS)
    with pytest.raises(MappingError, match="direction"):
        fit_mapping_curve(np.arange(10.0), np.arange(10.0), direction="up", y_limits=LIMITS)  # type: ignore[arg-type]
    with pytest.raises(MappingError, match="finite"):
        fit_mapping_curve(np.array([0, 1, np.nan, 3]), np.zeros(4), direction="rising",
                          y_limits=LIMITS)
    with pytest.raises(MappingError, match="limits"):
        fit_mapping_curve(np.arange(10.0), np.arange(10.0), direction="rising", y_limits=(2, 1))


# --- Eq. (1) ------------------------------------------------------------------------------------


def test_rescale_is_the_identity_for_the_original_range() -> None:
    x, y = quantised_pairs(lambda u: 0.2 + 1.5 * u**2)
    c = fit_mapping_curve(x, y, direction="rising", y_limits=LIMITS)
    r = rescale_curve(c, *c.domain, hard_limits=LIMITS)
    xs = np.linspace(*c.domain, 300)
    np.testing.assert_allclose(r(xs), c(xs), atol=1e-12)
    assert r.scale == 1.0 and r.limits == c.limits and r.range == pytest.approx(c.range)


def test_rescale_hand_computed_on_a_linear_f() -> None:
    # f(x) = 0.2 + x on [0.2, 0.6]; new range [0.1, 0.9]: s = 2, k = 1, a = 0.4;
    # Y = 0.4 + 1 (0.1 - 0.2) + 2 (f(u) - 0.4), u = 0.2 + (X - 0.1) / 2  =>  Y = 0.2 + X.
    r = rescale_curve(linear(0.2, 0.6, 0.4, 0.8), 0.1, 0.9, hard_limits=(0.0, 1.0))
    assert r.scale == pytest.approx(2.0) and r.offset == pytest.approx(-0.5)
    for X in (0.1, 0.35, 0.5, 0.8):
        assert r(X) == pytest.approx(0.2 + X)
    assert r(0.9) == 1.0  # 1.1, clipped to the hard limit
    assert r.range == pytest.approx((0.3, 1.0))  # 0.3..1.1, clamped by the hard limit 1.0
    assert r.limits == pytest.approx((0.0, 1.0))  # old limits mapped to -0.5..5.1, clamped
    # a falling line is extrapolated the same way: f(x) = 1.2 - x on [0.2, 0.6]
    rf = rescale_curve(linear(0.2, 0.6, 1.0, 0.6), 0.1, 0.9, hard_limits=(-1.0, 2.0))
    assert [rf(X) for X in (0.1, 0.9)] == [pytest.approx(1.1), pytest.approx(0.3)]


def test_rescale_hand_computed_on_a_parabola() -> None:
    # f = x^2 on [0, 1], new range [0, 2]: s = 2, a = 0, k = 1: Y = 2 (X / 2)^2 = X^2 / 2.
    r = rescale_curve(parabola(), 0.0, 2.0, hard_limits=(-10.0, 10.0))
    for X in (0.0, 0.5, 1.0, 1.5, 2.0):
        assert r(X) == pytest.approx(X * X / 2, abs=1e-6)
    assert r.range == pytest.approx((0.0, 2.0), abs=1e-6)  # ends on the chord y = x
    assert r(-1.0) == r(0.0) and r(5.0) == r(2.0)  # held outside [X0, X1]


def test_rescale_is_continuous_at_the_old_domain() -> None:
    x, y = quantised_pairs(lambda u: 0.3 + np.sin(2 * u))
    c = fit_mapping_curve(x, y, direction="rising", y_limits=LIMITS)
    xs = np.linspace(*c.domain, 400)
    for eps in (1e-2, 1e-3, 1e-4):
        r = rescale_curve(c, c.domain[0], c.domain[1] + eps, hard_limits=LIMITS)
        assert np.max(np.abs(r(xs) - c(xs))) < 10 * eps  # O(eps), no jump
        r = rescale_curve(c, c.domain[0] - eps, c.domain[1], hard_limits=LIMITS)
        assert np.max(np.abs(r(xs) - c(xs))) < 10 * eps


@pytest.mark.parametrize("curve", ["rising", "falling", "parabola"])
def test_rescaled_output_range_grows_monotonically_with_the_input_range(curve: str) -> None:
    c = {"rising": linear(0.3, 0.6, 0.2, 1.0), "falling": linear(0.3, 0.6, 1.0, 0.2),
         "parabola": parabola()}[curve]
    x0, x1 = c.domain
    prev = c.range
    for grow in np.linspace(0.0, 0.3, 16)[1:]:  # widen the finger range at both ends
        r = rescale_curve(c, x0 - grow, x1 + 0.5 * grow, hard_limits=(-10.0, 10.0))
        assert r.range[0] <= prev[0] + 1e-12 and r.range[1] >= prev[1] - 1e-12  # nested
        assert r.range[1] - r.range[0] == pytest.approx((c.range[1] - c.range[0]) * r.scale)
        prev = r.range
    r = rescale_curve(c, x0 + 0.05, x1 - 0.05, hard_limits=(-10.0, 10.0))  # a smaller swing
    assert r.range[1] - r.range[0] < c.range[1] - c.range[0]


def test_rescaled_limits_are_clamped_to_the_hard_limits() -> None:
    c = linear(0.2, 0.6, 0.4, 1.2, limits=(0.0, 1.5))
    r = rescale_curve(c, 0.0, 1.0, hard_limits=(-0.05, 2.0))
    assert r.limits[0] >= -0.05 and r.limits[1] <= 2.0
    v = r(np.linspace(-1, 2, 301))
    assert v.min() >= r.limits[0] and v.max() <= r.limits[1]
    assert all(r.limits[0] <= r(float(X)) <= r.limits[1] for X in np.linspace(0, 1, 11))
    with pytest.raises(MappingError, match="X0 < X1"):
        rescale_curve(c, 0.5, 0.5, hard_limits=(0, 1))
    with pytest.raises(MappingError, match="miss the hard limits"):
        rescale_curve(c, 5.0, 5.4, hard_limits=(0.0, 1.0))
    assert isinstance(r, RescaledCurve) and isinstance(r(0.3), float)


# --- PhaseTracker ---------------------------------------------------------------------------


def run_tracker(x: np.ndarray, t: np.ndarray, **kw: float) -> tuple[PhaseTracker, list]:
    pt = PhaseTracker(**kw)
    flips = []
    for ti, xi in zip(t.tolist(), x.tolist(), strict=True):
        phase = pt.update(xi, ti)
        if pt.flipped:
            flips.append((ti, phase))
    return pt, flips


def quantised_sine(period: float, amp_counts: float, noise: float, seed: int,
                   n: int = 1800) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / 60.0
    rng = np.random.default_rng(seed)
    clean = 0.5 + amp_counts * COUNT * np.sin(2 * np.pi * t / period - np.pi / 2)  # starts at a pit
    return t, np.round((clean + rng.uniform(-noise, noise, n) * COUNT) / COUNT) * COUNT, clean


def test_phase_tracker_flips_once_per_half_cycle_with_bounded_latency() -> None:
    period, amp = 1.0, 20.0
    t, x, _ = quantised_sine(period, amp, 0.99, seed=1)
    pt, flips = run_tracker(x, t)
    true = 0.5 * period * np.arange(1, 80)  # tips at 0.5, 1.5, ...; pits at 1.0, 2.0, ...
    latency_s = period / (2 * np.pi) * math.acos(1 - (3 + 2.5) / amp) + 1 / 60  # h + rounding
    confirmed = true[true < t[-1] - latency_s]
    assert len(flips) == confirmed.size == pt.n_flips
    delays = np.array([ft for ft, _ in flips]) - confirmed
    assert np.all(delays >= 0) and np.all(delays <= latency_s)
    assert [p for _, p in flips[:3]] == ["falling", "rising", "falling"]
    assert pt.period == pytest.approx(period, rel=0.02)
    lo, hi = pt.cycle_range
    assert lo == pytest.approx(0.5 - amp * COUNT, abs=2 * COUNT)
    assert hi == pytest.approx(0.5 + amp * COUNT, abs=2 * COUNT)


def test_phase_tracker_progress_and_ranges() -> None:
    t, x, _ = quantised_sine(1.2, 18.0, 0.0, seed=0, n=600)
    pt = PhaseTracker()
    assert pt.current_range is None and pt.cycle_range is None and pt.period is None
    prog = []
    for ti, xi in zip(t.tolist(), x.tolist(), strict=True):
        pt.update(xi, ti)
        prog.append((pt.phase, pt.progress))
    assert pt.primed and all(0.0 <= p <= 1.0 for _, p in prog)
    tail = [p for ph, p in prog[-30:] if ph == pt.phase]
    assert tail == sorted(tail)  # progress only grows within a half-cycle
    assert pt.previous_range[1] - pt.previous_range[0] == pytest.approx(36 * COUNT, abs=2 * COUNT)
    assert pt.last_tip is not None and pt.last_pit is not None
    with pytest.raises(MappingError):
        PhaseTracker(hysteresis_counts=0)


@settings(max_examples=30, deadline=None)
@given(period=st.floats(0.6, 2.0), amp=st.floats(10.0, 30.0), noise=st.floats(0.0, 0.99),
       seed=st.integers(0, 2**31))
def test_phase_tracker_property(period: float, amp: float, noise: float, seed: int) -> None:
    t, x, _ = quantised_sine(period, amp, noise, seed, n=int(6 * period * 60))
    _, flips = run_tracker(x, t)
    true = 0.5 * period * np.arange(1, 20)
    latency = period / (2 * np.pi) * math.acos(1 - (3 + 2.5) / amp) + 1 / 60
    assert len(flips) in (np.count_nonzero(true < t[-1] - latency),
                          np.count_nonzero(true < t[-1]))  # the last one may be pending
    assert all(a[1] != b[1] for a, b in pairwise(flips))  # strictly alternating
    for (ft, _), tt in zip(flips, true, strict=False):
        assert tt <= ft <= tt + latency
