"""Where the package's data lives: MJCF models and scenario files.

An installed wheel carries them as ``simglove/models`` and ``simglove/scenarios`` (pyproject's
``force-include``); a source checkout keeps them in the repository's ``models/`` and ``scenarios/``
next to the package. Both layouts are found without configuration.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from simglove.errors import ModelError, ScenarioError, unknown_choice

_REPO = Path(__file__).resolve().parent.parent


def _data_dir(name: str) -> Path:
    """``simglove/<name>`` inside the installed package if present, else ``<repo>/<name>``."""
    packaged = files("simglove") / name
    if packaged.is_dir():
        return Path(str(packaged))
    return _REPO / name


def models_dir() -> Path:
    """Folder holding the MJCF models (``hand.xml``, ...)."""
    return _data_dir("models")


def scenarios_dir() -> Path:
    """Folder holding the virtual-hand scenario files (``walk.toml``, ...)."""
    return _data_dir("scenarios")


def _names(folder: Path, suffix: str) -> list[str]:
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob(f"*{suffix}") if p.is_file())


def model_path(name: str) -> Path:
    """Path of model ``name`` (``"hand"`` or ``"hand.xml"``); :class:`ModelError` lists the models."""
    stem = name[:-4] if name.endswith(".xml") else name
    path = models_dir() / f"{stem}.xml"
    if not path.is_file():
        raise ModelError(unknown_choice("model", name, _names(models_dir(), ".xml") or ["(none)"]))
    return path


def scenario_path(name: str) -> Path:
    """Path of scenario ``name`` (``"walk"`` or ``"walk.toml"``); :class:`ScenarioError` lists them."""
    stem = name[:-5] if name.endswith(".toml") else name
    path = scenarios_dir() / f"{stem}.toml"
    if not path.is_file():
        raise ScenarioError(
            unknown_choice("scenario", name, _names(scenarios_dir(), ".toml") or ["(none)"])
        )
    return path


def scenario_names() -> list[str]:
    """Names of the bundled scenarios."""
    return _names(scenarios_dir(), ".toml")
