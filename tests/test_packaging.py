"""A non-editable install (a built wheel) still finds its models and scenarios."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_wheel_ships_models_and_scenarios_and_finds_them(tmp_path: Path) -> None:
    pytest.importorskip("hatchling")
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(wheels)], check=True, capture_output=True)
    (whl,) = wheels.glob("simglove-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    for f in ("simglove/models/humanoid.xml", "simglove/models/hand.xml", "simglove/scenarios/hop.toml",
              "simglove/py.typed"):
        assert f in names, f
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                    str(whl)], check=True, capture_output=True)
    code = ("import simglove, simglove.resources as r; "
            "print(simglove.__file__); print(r.model_path('humanoid')); print(r.scenario_path('hop'))")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert all(p.startswith(str(site)) for p in out), out  # the installed copy, not the source tree
