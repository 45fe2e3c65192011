"""Output paths of the command line, checked before any work (:func:`check_outputs`): an output is never
one of the command's inputs or another output, a folder, or in a folder that is not there, and an
existing take is never replaced (:func:`refuse_existing_take`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from simglove.errors import OutputError

#: argparse destinations of the files a command reads, and of the files it writes (``demo --out`` and
#: ``--plots`` are folders, created; ``export-csv``'s default output is derived in the command).
_INPUTS = ("motion", "glove", "mapping", "path", "partial", "scenario", "topology")
_OUTPUTS = ("out", "render", "metrics", "take_out", "record", "stats", "report")
#: Video file suffixes ``--render`` takes (ffmpeg's containers for H.264).
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
#: ``(command, destination)`` of the outputs that are glove takes: a take is a performance that cannot
#: be made again, so an existing one is never replaced (as ``record`` and ``live --record`` refuse).
_TAKE_OUTPUTS = {("hand", "out"), ("capture", "take_out"), ("perform", "take_out")}


def _option(dest: str, positional: bool) -> str:
    return dest.upper() if positional else "--" + dest.replace("_", "-")


def refuse_existing_take(path: Path, option: str) -> None:
    """Raise OutputError if the take file ``path`` (given by ``option``) exists."""
    if path.exists():
        raise OutputError(f"{option} {path} exists: a take is never overwritten; write it to another path "
                          f"or move it away first")


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, a file output that is one of the command's input files or another
    output, that is a folder, or whose folder does not exist (a typo would otherwise lose the input or
    leave stray folders; a live performance would end in a failed write). Raises OutputError."""
    positional = {"path", "partial"}
    inputs: dict[Path, str] = {}
    for dest in _INPUTS:
        v = getattr(args, dest, None)
        if isinstance(v, str) and v and Path(v).is_file():
            inputs[Path(v).resolve()] = _option(dest, dest in positional)
    seen: dict[Path, str] = {}
    for dest in _OUTPUTS:
        v = getattr(args, dest, None)
        if not isinstance(v, str) or not v or (dest == "out" and args.command == "demo"):
            continue
        p, opt = Path(v).resolve(), _option(dest, False)
        if p in inputs:
            raise OutputError(f"{opt} {v} is the input {inputs[p]}: it would be overwritten; write to "
                              f"another path")
        if p in seen:
            raise OutputError(f"{opt} and {seen[p]} are the same file {v}: give each its own path")
        if p.is_dir():
            raise OutputError(f"{opt} {v} is a folder: give a file path")
        if dest == "render" and p.suffix.lower() not in VIDEO_SUFFIXES:
            raise OutputError(f"{opt} {v}: a video's name ends in {', '.join(VIDEO_SUFFIXES)} (ffmpeg picks "
                              f"the container by it)")
        if (args.command, dest) in _TAKE_OUTPUTS and p.exists():
            refuse_existing_take(p, opt)
        if not p.parent.is_dir():
            what = ("is a file, not a folder" if p.parent.exists()
                    else "does not exist (create it first)")
            raise OutputError(f"{opt} {v}: {p.parent} {what}")
        seen[p] = opt
