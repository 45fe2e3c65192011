"""Scenario files, their validation, and the data-folder resolver (no physics here)."""

from __future__ import annotations

from pathlib import Path

import pytest

from simglove.errors import ModelError, ScenarioError
from simglove.hand.scenario import SCENARIO_KEYS, Scenario, load_scenario
from simglove.resources import model_path, models_dir, scenario_names, scenario_path, scenarios_dir

BUNDLED = ("mimic-walk", "walk", "big-strides", "run", "hop", "zigzag", "turn")


def test_all_bundled_scenarios_load_and_are_documented() -> None:
    assert set(BUNDLED) <= set(scenario_names())
    for name in BUNDLED:
        sc = load_scenario(name)
        assert sc.name == name
        text = scenario_path(name).read_text()
        assert text.lstrip().startswith("#"), f"{name}.toml must open with its documentation"
        assert sc.description


def test_scenarios_differ_as_described() -> None:
    walk, big, run, hop = (load_scenario(n) for n in ("walk", "big-strides", "run", "hop"))
    assert big.gait.cadence_hz < walk.gait.cadence_hz and big.gait.stride_m > walk.gait.stride_m
    assert run.gait.cadence_hz > walk.gait.cadence_hz and run.gait.stride_m > walk.gait.stride_m
    assert run.gait.duty < 0.5 < walk.gait.duty
    assert hop.gait.style == "hop" and hop.gait.spread_deg > 10 and hop.gait.bounce_m > 0.01
    assert load_scenario("zigzag").path.kind == "zigzag"
    assert load_scenario("turn").path.kind == "turn"
    assert load_scenario("mimic-walk").mode == "mimic"


def test_unknown_scenario_lists_the_bundled_ones() -> None:
    with pytest.raises(ScenarioError) as err:
        load_scenario("moonwalk")
    for name in BUNDLED:
        assert name in str(err.value)


def test_file_path_and_unknown_keys(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('duration_s = 3\n[gait]\ncadence_hz = 1.5\n[path]\nkind = "turn"\n')
    sc = load_scenario(f)
    assert sc.name == "mine" and sc.gait.cadence_hz == 1.5 and sc.duration_s == 3.0
    f.write_text("[gait]\ncadense_hz = 1.5\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(f))
    assert "cadense_hz" in str(err.value) and "cadence_hz" in str(err.value)
    f.write_text("[gate]\ncadence_hz = 1.5\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(f))
    assert "gait" in str(err.value)
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "absent.toml")


@pytest.mark.parametrize(
    "text, needle",
    [
        ('[gait]\nstyle = "skip"\n', "walk"),
        ("[gait]\ncadence_hz = -1.0\n", "cadence_hz"),
        ('[gait]\ncadence_hz = "fast"\n', "cadence_hz"),
        ("[gait]\nduty = 0.99\n", "duty"),
        ('[path]\nkind = "circle"\n', "zigzag"),
        ("[path]\nzigzag_steps = 0\n", "zigzag_steps"),
        ("seed = -3\n", "seed"),
        ('mode = "dance"\n', "mimic"),
        ("[mimic]\ndelay_s = 0.01\ndelay_drift_s = 0.05\n", "delay_drift_s"),
        ("[noise]\nbend_counts = 1e9\n", "bend_counts"),
        ("duration_s = [1]\n", "duration_s"),
        ("this is not toml", "TOML"),
    ],
)
def test_bad_values_are_named(tmp_path: Path, text: str, needle: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=needle):
        load_scenario(f)


def test_keys_table_and_overrides() -> None:
    assert "cadence_hz" in SCENARIO_KEYS["gait"] and "gait" in SCENARIO_KEYS[""]
    sc = Scenario().with_overrides(seed=5, duration_s=2.0)
    assert sc.seed == 5 and sc.duration_s == 2.0
    with pytest.raises(ScenarioError, match="seed"):
        Scenario().with_overrides(sead=5)
    assert Scenario().gait.speed_m_s == pytest.approx(0.035)


def test_resources_resolve_and_list() -> None:
    assert (models_dir() / "hand.xml").is_file()
    assert model_path("hand") == model_path("hand.xml")
    assert scenarios_dir().is_dir()
    with pytest.raises(ModelError, match="hand"):
        model_path("foot")
    with pytest.raises(ScenarioError, match="walk"):
        scenario_path("nope")


def test_a_bundled_name_wins_over_a_same_named_local_file(tmp_path, monkeypatch) -> None:
    (tmp_path / "run").write_text("#!/bin/sh\nexec something\n")  # e.g. bench/run, a script
    monkeypatch.chdir(tmp_path)
    assert load_scenario("run").name == "run"
    (tmp_path / "mine").write_text(scenario_path("walk").read_text())
    assert load_scenario("mine").gait == load_scenario("walk").gait  # not bundled: the file
