"""The virtual hand: a simulated right hand finger-walking on a desk inside a simulated P5 glove.

Every test, demo and regression runs without hardware through this package::

    from simglove.hand import synthesize_take
    perf = synthesize_take("walk", seed=3)          # HandPerformance
    perf.take                                      # the GloveTake the P5 path would give
    perf.contacts["index"]                         # ground-truth (start_s, end_s) intervals

Modules: :mod:`~simglove.hand.scenario` (TOML scenarios), :mod:`~simglove.hand.model` (the MJCF),
:mod:`~simglove.hand.kinematics` and :mod:`~simglove.hand.plan` (the performer's intent),
:mod:`~simglove.hand.performer` (MuJoCo simulation, ground truth), :mod:`~simglove.hand.mimic`
(capture-stage mimicking of a reference motion), :mod:`~simglove.hand.sensors` (bend sensors,
tracker, P5 encode/decode), :mod:`~simglove.hand.synth` (the entry point, the ``virtual:`` glove
source), :mod:`~simglove.hand.video` (rendering).

Importing this package registers the ``virtual:SCENARIO`` glove source
(:func:`simglove.glove.source.open_source`).
"""

from simglove.glove.source import register_source
from simglove.hand.mimic import MimicReference
from simglove.hand.scenario import Scenario, load_scenario
from simglove.hand.synth import (
    HandPerformance,
    VirtualSource,
    _virtual_factory,
    perform_scenario,
    synthesize_take,
)
from simglove.hand.video import render_performance

register_source("virtual", _virtual_factory)

__all__ = [
    "HandPerformance",
    "MimicReference",
    "Scenario",
    "VirtualSource",
    "load_scenario",
    "perform_scenario",
    "render_performance",
    "synthesize_take",
]
