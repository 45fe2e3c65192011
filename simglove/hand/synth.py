"""The virtual hand's public entry point: scenario in, glove take (plus ground truth) out.

:func:`synthesize_take` loads a scenario, performs it with MuJoCo physics
(:mod:`simglove.hand.performer`), reads the virtual glove (:mod:`simglove.hand.sensors`) and returns
a :class:`HandPerformance`. The same seed gives the same take bit for bit: all randomness comes from
one seed, split into a *performer* stream and a *sensor* stream (so changing a noise level does not
change what the hand did), and MuJoCo is deterministic.

:class:`VirtualSource` serves a synthesised take as a glove source (``virtual:SCENARIO``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simglove.errors import GloveError, ScenarioError, ValidationError
from simglove.glove.source import GloveFrame, GloveSource
from simglove.glove.take import GloveTake, take_frames
from simglove.hand.mimic import MimicReference, ReferenceLike, mimic_drive, resolve_reference
from simglove.hand.model import LEGS, load_hand_model
from simglove.hand.performer import Performance, perform
from simglove.hand.plan import MotionPlan, Twitch
from simglove.hand.scenario import Scenario, load_scenario
from simglove.hand.sensors import DESK_TO_TAKE, GloveSignals, glove_signals, make_take

FloatArray = NDArray[np.float64]

#: Duration of the builtin reference when a mimic scenario leaves ``duration_s`` at 0.
BUILTIN_REFERENCE_S = 12.0


@dataclass(frozen=True, eq=False)
class HandPerformance:
    """A synthesised take and the ground truth behind it.

    Attributes:
        take: the glove take, exactly as the P5 decode path produced it.
        scenario: the scenario as performed (mode, duration, seed and rate actually used).
        seed: the seed.
        t: ``(N,)`` physics step times, seconds from take start.
        contacts: ``"index"`` / ``"middle"`` -> ``(K, 2)`` ground-truth fingertip-on-desk intervals
            ``[start_s, end_s)`` (MuJoCo touch sensors).
        slip_m: same keys -> ``(K,)`` distance each fingertip slid during each contact, metres.
        palm_pos: ``(N, 3)`` simulated wrist position, desk frame, metres (``+ DESK_TO_TAKE`` for
            the take frame; the axes agree).
        palm_quat: ``(N, 4)`` simulated wrist orientation, wxyz (desk and take axes agree).
        qpos: ``(N, nq)`` MuJoCo joint positions for rendering, or ``None`` (``record_states``).
        twitches: the injected unintended twitches (times, finger, size).
        lag_s: ``(N,)`` the mimic performer's reaction lag, or ``None`` in perform mode.
        dropout: ``(T,)`` bool per take frame, tracking dropouts injected on purpose.
        reports: ``(T, 24)`` uint8 P5 reports the take was decoded from.
        reference: the motion mimicked (mimic mode) or ``None``.
        plan: what the performer aimed for (joint and wrist targets, planned stance).
        sensordata: ``(N, nsensordata)`` raw MuJoCo sensors.
    """

    take: GloveTake
    scenario: Scenario
    seed: int
    t: FloatArray
    contacts: dict[str, FloatArray]
    slip_m: dict[str, FloatArray]
    palm_pos: FloatArray
    palm_quat: FloatArray
    qpos: FloatArray | None
    twitches: tuple[Twitch, ...]
    lag_s: FloatArray | None
    dropout: NDArray[np.bool_]
    reports: NDArray[np.uint8]
    reference: MimicReference | None
    plan: MotionPlan
    sensordata: FloatArray

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if self.t.ndim != 1 or n == 0:
            raise ValidationError(f"HandPerformance.t must have shape (N>0,), got {self.t.shape}")
        for name, shape in (("palm_pos", (n, 3)), ("palm_quat", (n, 4))):
            if getattr(self, name).shape != shape:
                raise ValidationError(f"HandPerformance.{name} must have shape {shape}")
        if self.qpos is not None and self.qpos.shape[0] != n:
            raise ValidationError("HandPerformance.qpos must have one row per physics step")
        if set(self.contacts) != set(LEGS) or set(self.slip_m) != set(LEGS):
            raise ValidationError(f"contacts and slip_m must have the keys {', '.join(LEGS)}")
        for f in LEGS:
            iv = self.contacts[f]
            if iv.ndim != 2 or iv.shape[1] != 2 or np.any(iv[:, 1] < iv[:, 0]):
                raise ValidationError(f"contacts[{f!r}] must be (K, 2) [start, end) intervals")
        if self.dropout.shape != (self.take.n_frames,):
            raise ValidationError("HandPerformance.dropout must have one entry per take frame")

    @property
    def twitch_times(self) -> FloatArray:
        """``(M,)`` start times of the injected twitches, seconds."""
        return np.array([tw.time for tw in self.twitches], dtype=np.float64)

    def in_contact(self, finger: str, times: FloatArray) -> NDArray[np.bool_]:
        """Whether ``finger``'s tip was on the desk at each of ``times`` (s)."""
        iv = self.contacts[finger]
        t = np.asarray(times, dtype=np.float64)[:, None]
        return np.any((iv[None, :, 0] <= t) & (t < iv[None, :, 1]), axis=1)

    @property
    def palm_pos_take(self) -> FloatArray:
        """``(N, 3)`` simulated wrist position in the take frame (no tracker noise), metres."""
        return self.palm_pos + DESK_TO_TAKE


def _resolve(
    scenario: Scenario | str, reference: ReferenceLike | None, duration_s: float | None
) -> tuple[Scenario, MimicReference | None]:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise ScenarioError(f"scenario must be a Scenario or a name/path, got {type(sc).__name__}")
    if reference is not None and sc.mode != "mimic":
        sc = replace(sc, mode="mimic")
    if sc.mode != "mimic":
        return sc, None
    if reference is None:
        want = duration_s or sc.duration_s or BUILTIN_REFERENCE_S
        ref = MimicReference.synthetic(duration_s=float(want) + 0.5)
    else:
        ref = resolve_reference(reference)
    return sc, ref


def synthesize_take(
    scenario: Scenario | str,
    *,
    reference: ReferenceLike | None = None,
    seed: int | None = None,
    rate_hz: float | None = None,
    duration_s: float | None = None,
    record_states: bool = False,
) -> HandPerformance:
    """Perform ``scenario`` with the virtual hand and read it with the virtual glove.

    Args:
        scenario: a :class:`Scenario`, a bundled name (``"walk"``) or a ``.toml`` path.
        reference: the motion to mimic (a :class:`MimicReference` or a callable returning one);
            giving one switches the scenario to mimic mode. A mimic scenario without one mimics the
            builtin synthetic walk (:meth:`MimicReference.synthetic`).
        seed: overrides the scenario's seed.
        rate_hz: glove frame rate override (default the scenario's, 60 Hz).
        duration_s: take length override, seconds (mimic: default and at most the reference's
            length).
        record_states: keep MuJoCo ``qpos`` for :func:`render_performance`.

    Raises:
        ScenarioError: unknown or malformed scenario, bad overrides, an unusable reference.
        SimulationError: the physics went unstable.
    """
    sc, ref = _resolve(scenario, reference, duration_s)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValidationError(f"seed must be a whole number or None, got {seed!r}")
    seed = sc.seed if seed is None else int(seed)
    if seed < 0:
        raise ScenarioError(f"seed must be non-negative, got {seed}")
    rate = float(sc.rate_hz if rate_hz is None else rate_hz)
    if not np.isfinite(rate) or not 10.0 <= rate <= 500.0:
        raise ScenarioError(f"rate_hz must be in 10..500 Hz, got {rate_hz}")
    hm = load_hand_model()
    if ref is not None:
        dur = float(duration_s if duration_s is not None else sc.duration_s or ref.duration)
        dur = min(dur, ref.duration)
    else:
        dur = float(sc.duration_s if duration_s is None else duration_s)
    sc = replace(sc, seed=seed, rate_hz=rate, duration_s=dur)
    perf_seed, sensor_seed = np.random.SeedSequence(seed).spawn(2)
    rng_perf = np.random.default_rng(perf_seed)
    rng_sens = np.random.default_rng(sensor_seed)
    builder = None
    lag_of = None
    if ref is not None:
        builder = mimic_drive(hm, sc, ref)
        lag_of = builder.lag_of
    sim: Performance = perform(
        hm, sc, rng_perf, drive_builder=builder, duration_s=dur, record_qpos=record_states,
        lag_of=lag_of,
    )
    sig: GloveSignals = glove_signals(hm, sc, sim.t, sim.sensordata, dur, rng_sens, rate_hz=rate)
    return HandPerformance(
        take=make_take(sig, sc, seed),
        scenario=sc,
        seed=seed,
        t=sim.t,
        contacts={f: sim.contacts[f] for f in LEGS},
        slip_m={f: sim.slip_m[f] for f in LEGS},
        palm_pos=sim.palm_pos,
        palm_quat=sim.palm_quat,
        qpos=sim.qpos,
        twitches=sim.twitches,
        lag_s=sim.lag_s,
        dropout=sig.dropout,
        reports=sig.reports,
        reference=ref,
        plan=sim.plan,
        sensordata=sim.sensordata,
    )


#: The name the interface notes use for the same entry point.
perform_scenario = synthesize_take


class VirtualSource(GloveSource):
    """A glove source replaying a freshly synthesised take (``virtual:SCENARIO``).

    Args:
        scenario: bundled scenario name or ``.toml`` path.
        realtime: pace frames by the wall clock (as a live glove would); else as fast as read.
        seed, duration_s, rate_hz, reference: passed to :func:`synthesize_take`.
    """

    def __init__(
        self,
        scenario: str,
        *,
        realtime: bool = False,
        seed: int | None = None,
        duration_s: float | None = None,
        rate_hz: float | None = None,
        reference: ReferenceLike | None = None,
    ) -> None:
        if not scenario:
            raise GloveError("virtual source needs a scenario, e.g. virtual:walk")
        self.scenario = scenario
        self.realtime = bool(realtime)
        self._kw: dict[str, Any] = {
            "seed": seed, "duration_s": duration_s, "rate_hz": rate_hz, "reference": reference,
        }
        self.device = f"virtual:{scenario}"
        self.source_info = f"simglove.hand scenario={scenario}"
        self.performance: HandPerformance | None = None
        self._frames: list[GloveFrame] = []
        self._i = 0
        self._t0 = 0.0

    def open(self) -> None:
        if self.performance is not None:
            return
        self.performance = synthesize_take(self.scenario, **self._kw)
        take = self.performance.take
        self.rate_hz = take.rate_hz
        self.calibration = take.calibration
        self._frames = take_frames(take)
        self._i = 0
        self._t0 = time.monotonic()

    def read(self, timeout: float | None = None) -> GloveFrame | None:
        if self.performance is None:
            raise GloveError("VirtualSource is not open; use it as a context manager")
        if self._i >= len(self._frames):
            return None
        frame = self._frames[self._i]
        if self.realtime:
            wait = self._t0 + frame.t - time.monotonic()
            if timeout is not None and wait > timeout:
                time.sleep(max(timeout, 0.0))
                return None
            if wait > 0:
                time.sleep(wait)
        self._i += 1
        return frame

    @property
    def ended(self) -> bool:
        return self.performance is not None and self._i >= len(self._frames)


def _virtual_factory(arg: str, **kw: Any) -> GloveSource:
    return VirtualSource(arg, **kw)
