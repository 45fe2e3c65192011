"""Switch offsets: how the mapper passes on a jump without a pop.

Where a driven joint switches between its rising and falling curve (or Eq. 1 rescales it), the two
curves disagree, and where a half-cycle ends early the base-cycle phase steps. Either jump is carried as
an offset from the last output that decays to zero quadratically, over :data:`SWITCH_BLEND_S`, or
longer where the offset is large (:data:`SWITCH_SHED_RAD_S`, :data:`PHASE_SHED_RATE`), so that no frame
sheds too much of it. :class:`~simglove.mapping.perform.StreamingMapper.step` and the block path
(:mod:`simglove.mapping.block`) share these functions, which is what keeps the two bit for bit alike.
"""

from __future__ import annotations

import numpy as np

#: Where the rising and the falling curve meet (a tip or pit) they disagree: the finger is flat there
#: while the joint still moves, so neither curve knows where in that motion the joint is (20-25 deg
#: on the knees as captured, 40-90 deg once Eq. 1 rescales them for a run or big strides). The jump
#: is not passed on as a pop: at a switch the difference to the last output is carried as an offset
#: that decays to zero over this long (s), quadratically (docs/mapping.md: the price in identity RMS).
SWITCH_BLEND_S = 0.1
_INV_BLEND = 1.0 / SWITCH_BLEND_S
#: The fastest a switch offset is shed at its start (rad/s, twice this for the quadratic's slope): a
#: larger offset decays over ``|offset| / SWITCH_SHED_RAD_S`` instead of SWITCH_BLEND_S (a 40 deg
#: disagreement at a spurious early flip over 0.23 s, 5.7 deg a frame at 60 Hz, not 13).
SWITCH_SHED_RAD_S = 3.0
#: The base-cycle phase (cycles) of the undriven joints jumps where a half-cycle ends before its
#: expected duration or a twitch turns the finger: a step faster than this (cycles/s; a 180 steps/min
#: run advances 1.5) is a jump, not motion, and is taken over by an offset that decays as the switch
#: offsets do, over SWITCH_BLEND_S or ``|offset| /`` PHASE_SHED_RATE where that is longer (so that the
#: first frame sheds little of it). Without it the toes stepped up to 31° and the pelvis height 3 cm in
#: one frame (docs/mapping.md).
PHASE_JUMP_RATE = 4.0
PHASE_SHED_RATE = 1.0


def blend_phases(st: list[float], phases: list[float], times: list[float]) -> list[float]:
    """The phases (cycles, [0, 1]) the base cycle is read at, for raw ``phases`` at the delayed moments
    ``times`` (s), in order; ``st`` the blend's state ``[raw, time, output, offset, start, 1 / decay]`` of
    the last frame (``raw`` NaN before the first), updated in place. A raw phase is passed through
    unchanged (bit for bit) where no offset is decaying.

    Frame by frame (the arithmetic ``step`` and blocks share): a raw step faster than
    :data:`PHASE_JUMP_RATE` starts an offset from the last output; while an offset decays the output is
    ``raw + offset·(1 - (t - start) / decay)²`` (mod 1; held where the clock steps back). For a block the
    jumps are found at once and only the frames of a decaying offset are visited one by one."""
    n = len(phases)
    if n == 0:
        return []
    raw0, t0, out0, off, ts, inv = st
    if n == 1:
        jumps = [0] if raw0 == raw0 and abs((phases[0] - raw0 + 0.5) % 1.0 - 0.5) > (
            PHASE_JUMP_RATE * max(times[0] - t0, 0.005)) else []
    else:
        ph, tt = np.asarray(phases), np.asarray(times)
        dph = (np.diff(ph, prepend=raw0) + 0.5) % 1.0 - 0.5  # NaN at a first frame: no jump
        jumps = np.flatnonzero(np.abs(dph) > PHASE_JUMP_RATE * np.maximum(np.diff(tt, prepend=t0), 0.005)
                               ).tolist()
    out = list(phases)
    nxt = iter([*jumps, n])
    j = next(nxt)
    k = 0 if off else j
    while k < n:
        if k == j:  # a jump: an offset from the last output
            prev = out0 if k == 0 else out[k - 1]
            off = (prev - out[k] + 0.5) % 1.0 - 0.5
            ts, inv = times[k], switch_inv(off, PHASE_SHED_RATE)
            j = next(nxt)
        if off:
            t = times[k]
            om = 1.0 - (t - ts) * inv if t > ts else 1.0  # a clock stepping back holds the offset
            if om > 0.0:
                out[k] = (phases[k] + off * om * om) % 1.0
                k += 1
                continue
            off = 0.0
        k = j  # raw up to the next jump
    st[:] = (phases[-1], times[-1], out[-1], off, ts, inv)
    return out


def switch_inv(delta: float, shed: float | None = None) -> float:
    """1 / the decay time (s) of switch offset ``delta`` (rad, or cycles for the phase blend):
    SWITCH_BLEND_S, or ``|delta| / shed`` (default SWITCH_SHED_RAD_S) where that is longer."""
    a = abs(delta)
    if shed is None:
        shed = SWITCH_SHED_RAD_S
    return _INV_BLEND if a * _INV_BLEND <= shed else shed / a
