"""The headless regression command: a short run passes, a crossed threshold fails loudly."""

from __future__ import annotations

import json

import simglove.regress as regress
from simglove.cli import main


def test_short_regression_passes(tmp_path, capsys, monkeypatch) -> None:
    """A short run passes its quality thresholds (the timing one is left out here: a loaded machine
    must not fail a test; ``test_a_crossed_threshold_fails`` covers the failing path)."""
    monkeypatch.setattr(regress, "THRESHOLDS",
                        tuple(t for t in regress.THRESHOLDS if not t.metric.endswith("_us")))
    out = tmp_path / "r.json"
    rc = main(["regress", "--scenarios", "walk,hop", "--seconds", "4", "--no-physics", "--out", str(out)])
    assert rc == 0, capsys.readouterr().out
    data = json.loads(out.read_text())
    assert [r["scenario"] for r in data["runs"]] == ["walk", "hop"] and data["violations"] == []
    assert "within thresholds" in capsys.readouterr().out


def test_a_crossed_threshold_fails(monkeypatch, capsys) -> None:
    strict = (regress.Threshold("mapper_p99_us", "<=", 0.001, "impossible on purpose"),)
    monkeypatch.setattr(regress, "THRESHOLDS", strict)
    rc = main(["regress", "--scenarios", "walk", "--seconds", "3", "--no-physics"])
    out = capsys.readouterr().out
    assert rc == 1 and "REGRESSION" in out and "impossible on purpose" in out


def test_unknown_scenario_is_bad_input(capsys) -> None:
    assert main(["regress", "--scenarios", "moonwalk", "--no-physics"]) == 2
    assert "moonwalk" in capsys.readouterr().err


def test_threshold_table_is_well_formed() -> None:
    for th in regress.THRESHOLDS:
        assert th.op in regress._OPS and th.why and set(th.scenarios) <= set(regress.SCENARIOS)
