"""The benchmarks' command lines: ``--help`` explains and exits, bad options fail naming the problem."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
SCRIPTS = sorted(BENCH.glob("bench_*.py"))


def _run(script: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=120,
                          cwd=BENCH.parent)


def test_every_benchmark_is_covered():
    assert {p.stem for p in SCRIPTS} >= {"bench_balance", "bench_physics", "bench_mapping"}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_help_shows_the_docstring_and_measures_nothing(script):
    """``--help`` exits 0 at once with the script's own docstring (before this, the long benchmarks
    ran in full on ``--help``)."""
    r = _run(script, "--help")
    assert r.returncode == 0, r.stderr
    doc = ast.get_docstring(ast.parse(script.read_text()))
    assert doc and doc.splitlines()[0] in r.stdout
    assert "usage:" in r.stdout


@pytest.mark.parametrize("name", ["bench_balance", "bench_physics", "bench_bvh"])
def test_unknown_option_fails_naming_it(name):
    r = _run(BENCH / f"{name}.py", "--no-such-option")
    assert r.returncode == 2
    assert "--no-such-option" in r.stderr


def _bench_balance():
    sys.path.insert(0, str(BENCH))
    import bench_balance

    return bench_balance


def test_balance_config_reads_mode_and_fields():
    bb = _bench_balance()
    c = bb.balance_config("sampling", "samples=16,replan_s=0.04,groups=spine+knee")
    assert (c.samples, c.replan_s, c.groups) == (16, 0.04, ("spine", "knee"))
    assert type(c).__name__ == "SamplingConfig"
    w = bb.balance_config("simbicon", None)
    assert type(w).__name__ == "BalanceConfig" and w.mode == "simbicon"
    assert bb.balance_config(None, None) == type(w)()


@pytest.mark.parametrize("settings, words", [("sample=3", ["'sample'", "samples", "replan_s"]),
                                             ("samples", ["k=v", "'samples'"])])
def test_balance_config_names_a_bad_setting(settings, words):
    bb = _bench_balance()
    with pytest.raises(ValueError) as err:
        bb.balance_config("sampling", settings)
    for w in words:
        assert w in str(err.value)


def test_bad_setting_exits_with_the_message():
    r = _run(BENCH / "bench_balance.py", "--grid", "--mode", "sampling", "--set", "sample=3")
    assert r.returncode != 0
    assert "no field 'sample'" in r.stderr


def test_run_names_the_benchmarks_when_a_name_matches_none():
    r = subprocess.run([sys.executable, str(BENCH / "run"), "no_such_bench"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert "no_such_bench" in r.stderr and "bench_physics" in r.stderr
