"""Which finger drives which canonical joint (paper Sec. 4.1, Fig. 4), as a data table.

The paper's table (:meth:`Topology.default`): the index finger drives the left hip, left knee and
the *right* shoulder; the middle finger the right hip, right knee and left shoulder (arms swing
against the legs). Each joint is driven by at most one finger, so the inverse lookup is a function.

File format (JSON or TOML, by extension ``.json`` / ``.toml``)::

    [fingers]
    index = ["left_hip_flex", "left_knee", "right_shoulder_flex"]
    middle = ["right_hip_flex", "right_knee", "left_shoulder_flex"]

(JSON: ``{"fingers": {"index": [...], "middle": [...]}}``), exactly what :meth:`Topology.to_dict`
writes.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from simglove.canonical import JOINT_NAMES
from simglove.errors import MappingError, unknown_choice

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Finger names, in the glove's flex order (``docs/glossary.md``).
FINGERS = ("thumb", "index", "middle", "ring", "little")

_DEFAULT = (
    ("index", "left_hip_flex"), ("index", "left_knee"), ("index", "right_shoulder_flex"),
    ("middle", "right_hip_flex"), ("middle", "right_knee"), ("middle", "left_shoulder_flex"),
)


@dataclass(frozen=True, eq=False)
class Topology:
    """An ordered table of ``(finger, joint)`` pairs with forward and inverse lookups.

    Attributes:
        pairs: ``((finger, canonical joint), ...)`` in table order.
        forward: finger -> its joints (read-only mapping, fingers in table order).
        inverse: joint -> its finger (read-only mapping).
    """

    pairs: tuple[tuple[str, str], ...]
    forward: Mapping[str, tuple[str, ...]] = field(init=False, repr=False)
    inverse: Mapping[str, str] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            pairs = tuple((str(f), str(j)) for f, j in self.pairs)
        except (TypeError, ValueError):
            raise MappingError("topology: pairs must be (finger, joint) pairs") from None
        if not pairs:
            raise MappingError("topology: empty; map at least one finger to a joint")
        fwd: dict[str, list[str]] = {}
        inv: dict[str, str] = {}
        for finger, joint in pairs:
            if finger not in FINGERS:
                raise MappingError(unknown_choice("finger", finger, FINGERS))
            if joint not in JOINT_NAMES:
                raise MappingError(unknown_choice("canonical joint", joint, JOINT_NAMES))
            if joint in inv:
                raise MappingError(f"topology: joint {joint!r} is mapped twice (by {inv[joint]!r} "
                                   f"and {finger!r}); each joint takes one finger")
            inv[joint] = finger
            fwd.setdefault(finger, []).append(joint)
        object.__setattr__(self, "pairs", pairs)
        object.__setattr__(self, "forward", MappingProxyType({f: tuple(j) for f, j in fwd.items()}))
        object.__setattr__(self, "inverse", MappingProxyType(inv))

    @classmethod
    def default(cls) -> Topology:
        """The paper's Fig. 4 table."""
        return cls(_DEFAULT)

    @classmethod
    def from_dict(cls, d: Any) -> Topology:
        """From ``{"fingers": {finger: [joint, ...]}}``; errors name the bad key and the options."""
        if not isinstance(d, dict) or set(d) != {"fingers"}:
            keys = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise MappingError(f"topology: expected exactly the key 'fingers', got {keys}")
        fingers = d["fingers"]
        if not isinstance(fingers, dict):
            raise MappingError("topology: 'fingers' must map finger names to lists of joints")
        pairs = []
        for finger, joints in fingers.items():
            if isinstance(joints, str) or not isinstance(joints, (list, tuple)):
                raise MappingError(f"topology: fingers.{finger} must be a list of joint names")
            pairs += [(finger, j) for j in joints]
        return cls(tuple(pairs))

    @classmethod
    def from_file(cls, path: str | Path) -> Topology:
        """Read a ``.json`` or ``.toml`` table (module docstring)."""
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix not in (".json", ".toml"):
            opts = unknown_choice("extension", suffix, (".json", ".toml"))
            raise MappingError(f"topology file {p}: {opts}")
        try:
            text = p.read_text(encoding="utf-8")
            data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
        except OSError as e:
            raise MappingError(f"topology file {p}: cannot read: {e}") from None
        except UnicodeDecodeError as e:
            raise MappingError(f"topology file {p}: not a text file (byte {e.start} is not UTF-8)") from None
        except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
            raise MappingError(f"topology file {p}: not valid {suffix[1:].upper()}: {e}") from None
        try:
            return cls.from_dict(data)
        except MappingError as e:
            raise MappingError(f"topology file {p}: {e}") from None

    def to_dict(self) -> dict[str, dict[str, list[str]]]:
        return {"fingers": {f: list(js) for f, js in self.forward.items()}}

    def __iter__(self) -> Iterator[tuple[str, str]]:
        return iter(self.pairs)

    def __len__(self) -> int:
        return len(self.pairs)

    @property
    def fingers(self) -> tuple[str, ...]:
        """Fingers used, in table order."""
        return tuple(self.forward)

    @property
    def joints(self) -> tuple[str, ...]:
        """Joints driven, in table order."""
        return tuple(j for _, j in self.pairs)

    def joints_of(self, finger: str) -> tuple[str, ...]:
        """Joints driven by ``finger`` (empty for a known but unused finger)."""
        if finger not in FINGERS:
            raise MappingError(unknown_choice("finger", finger, FINGERS))
        return self.forward.get(finger, ())

    def finger_of(self, joint: str) -> str:
        """The finger driving ``joint``."""
        try:
            return self.inverse[joint]
        except KeyError:
            raise MappingError(unknown_choice("driven joint", joint, self.inverse)) from None
