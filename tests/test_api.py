"""The top-level API: every name of ``simglove.API`` is the object its module defines, loaded on first
use (``import simglove`` imports neither MuJoCo nor SciPy)."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import simglove


@pytest.mark.parametrize("name", sorted(simglove.API))
def test_each_top_level_name_is_its_modules_object(name: str) -> None:
    assert getattr(simglove, name) is getattr(importlib.import_module(simglove.API[name]), name)
    assert name in simglove.__all__ and name in dir(simglove)


def test_unknown_names_are_attribute_errors() -> None:
    with pytest.raises(AttributeError, match="no attribute 'edti'"):
        simglove.edti  # noqa: B018
    assert not hasattr(simglove, "mujoco")


def test_import_simglove_is_cheap() -> None:
    code = ("import sys, simglove; heavy = [m for m in ('mujoco', 'scipy', 'numpy') if m in sys.modules]; "
            "print(','.join(heavy)); simglove.edit; print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["", "True"]
