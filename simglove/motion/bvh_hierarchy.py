"""The HIERARCHY section of a BVH file: a token stream with line numbers and its parser.

Iterative (no recursion), so deeply nested files cannot overflow the stack; every problem raises
a :mod:`.bvh_errors` class naming the line. Values stay as written (file units, Y up).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from simglove.errors import BVHError
from simglove.motion.bvh_common import MAX_ABS_VALUE
from simglove.motion.bvh_errors import (
    BVHBraceError,
    BVHChannelError,
    BVHDuplicateJointError,
    BVHMissingOffsetError,
    BVHStructureError,
    BVHTruncatedError,
    BVHValueCountError,
    BVHValueError,
)
from simglove.motion.skeleton import VALID_CHANNELS

_CHANNEL_BY_LOWER = {c.lower(): c for c in VALID_CHANNELS}


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    index: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None


@dataclass
class _EndSite:
    parent: int
    line: int
    offset: tuple[float, float, float] | None = None


class _Tokens:
    """Lazy ``(token, line)`` stream over ``lines[:stop]``; braces are tokens of their own."""

    def __init__(self, lines: list[str], stop: int) -> None:
        self._it = self._gen(lines, stop)
        self._buf: tuple[str, int] | None = None
        self.last_line = max(stop, 1)

    @staticmethod
    def _gen(lines: list[str], stop: int) -> Iterator[tuple[str, int]]:
        for i in range(stop):
            line = lines[i]
            if "{" in line or "}" in line:
                line = line.replace("{", " { ").replace("}", " } ")
            for tok in line.split():
                yield tok, i + 1

    def peek(self) -> tuple[str, int] | None:
        if self._buf is None:
            self._buf = next(self._it, None)
        return self._buf

    def pop(self) -> tuple[str, int] | None:
        tok = self.peek()
        self._buf = None
        return tok

    def same_line(self, line: int) -> str | None:
        """Pop and return the next token if it is on ``line`` and not a brace."""
        tok = self.peek()
        if tok is None or tok[1] != line or tok[0] in ("{", "}"):
            return None
        self._buf = None
        return tok[0]


class HierarchyParser:
    """Recursive-descent parser for HIERARCHY, iterative (deep files cannot overflow the stack)."""

    def __init__(self, lines: list[str], motion_idx: int, path: str | None) -> None:
        self.toks = _Tokens(lines, motion_idx)
        self.has_motion = motion_idx < len(lines)
        self.motion_line = motion_idx + 1
        self.path = path
        self.joints: list[_Joint] = []
        self.ends: list[_EndSite] = []
        self.first_line: dict[str, int] = {}
        self.warnings: list[str] = []

    def fail(self, cls: type[BVHError], msg: str, line: int) -> BVHError:
        return cls(msg, path=self.path, line=line)

    def _eof(self, what: str) -> BVHError:
        if self.has_motion:
            return self.fail(BVHStructureError, f"MOTION reached while expecting {what}",
                             self.motion_line)
        return self.fail(BVHTruncatedError, f"file ends while expecting {what}",
                         self.toks.last_line)

    def _expect(self, word: str) -> int:
        tok = self.toks.pop()
        if tok is None:
            raise self._eof(word)
        if tok[0].upper() != word.upper():
            cls = BVHBraceError if word == "{" else BVHStructureError
            raise self.fail(cls, f"expected {word!r}, found {tok[0]!r}", tok[1])
        return tok[1]

    def _name(self, keyword: str, line: int) -> str:
        parts: list[str] = []
        while (t := self.toks.same_line(line)) is not None:
            parts.append(t)
        if not parts:
            raise self.fail(BVHStructureError, f"{keyword} without a name", line)
        name = "_".join(parts)
        if len(parts) > 1:
            self.warnings.append(f"line {line}: joint name {' '.join(parts)!r} read as {name!r}")
        if name in self.first_line:
            first = self.first_line[name]
            raise self.fail(BVHDuplicateJointError,
                            f"duplicate joint name {name!r} (first at line {first})", line)
        self.first_line[name] = line
        return name

    def _numbers(self, line: int, what: str) -> tuple[float, float, float]:
        vals: list[float] = []
        while (t := self.toks.same_line(line)) is not None:
            vals.append(_number(t, line, what, self.path))
        if len(vals) != 3:
            raise self.fail(BVHValueCountError, f"{what} needs 3 numbers, found {len(vals)}", line)
        return (vals[0], vals[1], vals[2])

    def _channels(self, line: int) -> tuple[str, ...]:
        n_tok = self.toks.same_line(line)
        if n_tok is None or not n_tok.isdigit() or int(n_tok) not in (0, 3, 6):
            raise self.fail(BVHChannelError, f"CHANNELS count must be 0, 3 or 6, got {n_tok!r}",
                            line)
        names: list[str] = []
        while (t := self.toks.same_line(line)) is not None:
            if t.lower() not in _CHANNEL_BY_LOWER:
                raise self.fail(BVHChannelError,
                                f"unknown channel {t!r}; valid: {', '.join(VALID_CHANNELS)}", line)
            names.append(_CHANNEL_BY_LOWER[t.lower()])
        n = int(n_tok)
        if len(names) != n:
            raise self.fail(BVHChannelError, f"CHANNELS {n} lists {len(names)} names", line)
        n_pos = sum(c.endswith("position") for c in names)
        if len(set(names)) != n or n_pos not in (0, 3) or n - n_pos not in (0, 3):
            raise self.fail(BVHChannelError,
                            f"channels {' '.join(names)}: need 3 distinct rotations and/or "
                            "3 distinct positions", line)
        return tuple(names)

    def parse(self) -> None:
        if self.toks.peek() is None:
            raise self.fail(BVHStructureError, "empty file: no HIERARCHY section", 1)
        self._expect("HIERARCHY")
        root_line = self._expect("ROOT")
        self.joints.append(_Joint(self._name("ROOT", root_line), -1, root_line, 0))
        self._expect("{")
        stack: list[_Joint | _EndSite] = [self.joints[0]]
        while stack:
            top = stack[-1]
            if isinstance(top, _Joint):
                what = f"{'ROOT' if top.index == 0 else 'JOINT'} {top.name}"
            else:
                what = "End Site"
            tok = self.toks.pop()
            if tok is None:
                if self.has_motion:
                    raise self.fail(BVHBraceError, f"{what} (line {top.line}) is not closed "
                                    "before MOTION", self.motion_line)
                raise self.fail(BVHTruncatedError, f"file ends inside {what} opened at line "
                                f"{top.line}", self.toks.last_line)
            t, line = tok
            word = t.upper()
            if word == "OFFSET":
                if top.offset is not None:
                    raise self.fail(BVHStructureError, f"second OFFSET in {what}", line)
                top.offset = self._numbers(line, "OFFSET")
            elif word == "CHANNELS" and isinstance(top, _Joint):
                if top.channels is not None:
                    raise self.fail(BVHStructureError, f"second CHANNELS in {what}", line)
                top.channels = self._channels(line)
            elif word == "JOINT" and isinstance(top, _Joint):
                self.joints.append(_Joint(self._name("JOINT", line), top.index, line,
                                          len(self.joints)))
                self._expect("{")
                stack.append(self.joints[-1])
            elif word == "END" and isinstance(top, _Joint):
                if (self.toks.same_line(line) or "").upper() != "SITE":
                    raise self.fail(BVHStructureError, "expected 'End Site'", line)
                self.ends.append(_EndSite(top.index, line))
                self._expect("{")
                stack.append(self.ends[-1])
            elif t == "}":
                self._close(stack.pop(), what)
            elif t == "{":
                raise self.fail(BVHBraceError, f"unexpected '{{' in {what}", line)
            else:
                allowed = "OFFSET or '}'" if isinstance(top, _EndSite) else \
                    "OFFSET, CHANNELS, JOINT, End Site or '}'"
                raise self.fail(BVHStructureError, f"unexpected {t!r} in {what} (expected "
                                f"{allowed})", line)
        tok = self.toks.pop()
        if tok is not None:
            if tok[0] == "}":
                raise self.fail(BVHBraceError, "unmatched '}'", tok[1])
            raise self.fail(BVHStructureError, f"unexpected {tok[0]!r} after the ROOT block "
                            "(one skeleton per file; expected MOTION)", tok[1])
        if not self.has_motion:
            raise self.fail(BVHTruncatedError, "file ends before the MOTION section",
                            self.toks.last_line)

    def _close(self, node: _Joint | _EndSite, what: str) -> None:
        if node.offset is None:
            raise self.fail(BVHMissingOffsetError, f"{what} has no OFFSET", node.line)
        if isinstance(node, _Joint) and node.channels is None:
            raise self.fail(BVHChannelError, f"{what} has no CHANNELS", node.line)


def _number(tok: str, line: int, what: str, path: str | None) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise BVHValueError(f"non-numeric {what} value {tok!r}", path=path, line=line) from None
    if not math.isfinite(v) or abs(v) > MAX_ABS_VALUE:
        raise BVHValueError(f"{what} value {tok!r} is NaN, infinite or absurd "
                            f"(|v| > {MAX_ABS_VALUE:g})", path=path, line=line)
    return v
