"""Output paths of the command line, checked before any work (:func:`check_outputs`): an output is never
one of the command's inputs (the mapping's base motion included) or another output, by path or by hard
link; never a folder, an empty name, or in a folder that is not there; and no output replaces an
existing take (:func:`refuse_existing_take`), a performance that cannot be made again. ``demo --out``
is a folder of its own (:func:`check_demo_folder`)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from simglove.errors import OutputError

#: argparse destinations of the files a command reads, and of the files it writes; ``--plots`` names a
#: folder (created); ``export-csv``'s default output is derived in the command.
_INPUTS = ("motion", "glove", "mapping", "path", "partial", "scenario", "topology")
_OUTPUTS = ("out", "render", "metrics", "take_out", "record", "stats", "report")
_FOLDERS = ("plots",)
#: Options whose destination is spelt otherwise, ``(command, destination)``: the name to say.
_SPELLING = {("live", "record"): "--take-out", ("live", "stats"): "--metrics"}
#: Video file suffixes ``--render`` takes (ffmpeg's containers for H.264).
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
#: ``(command, destination)`` of the outputs that are glove takes.
_TAKE_OUTPUTS = {("hand", "out"), ("capture", "take_out"), ("perform", "take_out"), ("live", "record"),
                 ("record", "out")}


def _option(args: argparse.Namespace, dest: str) -> str:
    if dest in ("path", "partial"):
        return dest.upper()
    return _SPELLING.get((getattr(args, "command", None), dest), "--" + dest.replace("_", "-"))


def _key(p: Path) -> tuple[object, ...]:
    """What makes two paths one file: device and inode where it exists (hard links, case-insensitive
    disks), else the resolved path."""
    try:
        st = p.stat()
    except OSError:
        return ("path", str(p.resolve()))
    return ("inode", st.st_dev, st.st_ino)


def is_take_file(p: Path) -> bool:
    """Whether ``p`` is an existing take, by its content whatever its name
    (:func:`~simglove.glove.take.is_take`), or a recording's journal."""
    from simglove.glove.recorder import MAGIC
    from simglove.glove.take import is_take

    try:
        with open(p, "rb") as fh:
            if fh.read(len(MAGIC)) == MAGIC:
                return True
    except OSError:
        return False
    return is_take(p)


def refuse_existing_take(path: Path, option: str) -> None:
    """Raise OutputError if the take file ``path`` (given by ``option``) exists (an empty file, a
    placeholder such as ``mktemp`` makes, holds no take and may be written)."""
    if path.exists() and not (path.is_file() and path.stat().st_size == 0):
        raise OutputError(f"{option} {path} exists: a take is never overwritten; write it to another path "
                          f"or move it away first")


#: Motion spec prefixes that name no file.
MOTION_PREFIXES = ("builtin:", "probe:")


def base_motion_file(spec: str, mapping: str | os.PathLike[str]) -> str | None:
    """The file a mapping's recorded base motion ``spec`` reads: the path as recorded, else the file of
    that name beside the mapping (a folder moved or shared with its clip); None if neither is there.
    ``builtin:`` and ``probe:`` specs come back as they are."""
    if spec.startswith(MOTION_PREFIXES) or Path(spec).is_file():
        return spec
    beside = Path(mapping).parent / Path(spec).name
    return str(beside) if beside.is_file() else None


def _mapping_motion(mapping: str) -> str | None:
    """The base motion file a mapping file records, as :func:`base_motion_file` finds it (None if it
    records none or is unreadable: the command itself then says why)."""
    try:
        spec = json.loads(Path(mapping).read_text()).get("provenance", {}).get("base_motion_spec")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(spec, str) or spec.startswith(MOTION_PREFIXES):
        return None
    return base_motion_file(spec, mapping)


def _inputs(args: argparse.Namespace) -> dict[tuple[object, ...], str]:
    inputs: dict[tuple[object, ...], str] = {}
    for dest in _INPUTS:
        v = getattr(args, dest, None)
        if isinstance(v, str) and v:
            f = v.removeprefix("file:") if dest == "glove" else v
            if Path(f).is_file():
                inputs[_key(Path(f))] = _option(args, dest)
    mapping = getattr(args, "mapping", None)
    if isinstance(mapping, str) and getattr(args, "motion", None) is None and Path(mapping).is_file():
        base = _mapping_motion(mapping)
        if base is not None:
            inputs[_key(Path(base))] = f"base motion {base} (the one {mapping} was captured with)"
    return inputs


def _check_place(p: Path, v: str, opt: str) -> None:
    """The folder of output ``v`` must exist as given (a ``..`` through a missing folder fails)."""
    parent = os.path.dirname(v) or "."
    if not os.path.isdir(parent):
        what = "is a file, not a folder" if os.path.exists(parent) else "does not exist (create it first)"
        raise OutputError(f"{opt} {v}: {parent} {what}")


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, an output that would lose an input or a take, or could not be written
    (see the module docstring). Raises OutputError."""
    command = getattr(args, "command", None)
    inputs = _inputs(args)
    seen: dict[tuple[object, ...], str] = {}
    for dest in (*_OUTPUTS, *_FOLDERS):
        v = getattr(args, dest, None)
        if v is None or (dest == "out" and command == "demo"):
            continue
        opt = _option(args, dest)
        if not isinstance(v, str) or not v.strip():
            raise OutputError(f"{opt} is empty: give a path")
        p = Path(v)
        _resolve(p, opt)
        k = _key(p)
        if k in inputs:
            raise OutputError(f"{opt} {v} is the input {inputs[k]}: it would be overwritten; write to "
                              f"another path")
        if k in seen:
            raise OutputError(f"{opt} and {seen[k]} are the same path {v}: give each its own")
        seen[k] = opt
        if dest in _FOLDERS:  # created with its parents
            if p.exists() and not p.is_dir():
                raise OutputError(f"{opt} {v} is a file: give a folder")
            continue
        if v.endswith(("/", os.sep)) or p.is_dir():
            raise OutputError(f"{opt} {v} is a folder: give a file path")
        _check_place(p, v, opt)
        if dest == "render" and p.suffix.lower() not in VIDEO_SUFFIXES:
            raise OutputError(f"{opt} {v}: a video's name ends in {', '.join(VIDEO_SUFFIXES)} (ffmpeg picks "
                              f"the container by it)")
        if (command, dest) in _TAKE_OUTPUTS:
            refuse_existing_take(p, opt)
        elif is_take_file(p):
            raise OutputError(f"{opt} {v} is a glove take: a take is never overwritten; write to another "
                              f"path")
    if command == "demo":
        check_demo_folder(Path(args.out))


def _resolve(p: Path, opt: str) -> Path:
    try:
        return p.resolve()
    except (OSError, RuntimeError) as err:  # a symlink loop (RuntimeError before Python 3.13)
        raise OutputError(f"{opt} {p}: cannot resolve the path ({err})") from None


def is_demo_folder(out: Path) -> bool:
    """Whether ``out`` is a folder an earlier demo wrote into: it holds the demo's marker (written
    first, so an interrupted demo's folder counts) or a report that starts as the demo's."""
    from simglove.demo import DEMO_MARKER, DEMO_TITLE

    if (out / DEMO_MARKER).is_file():
        return True
    heading = f"# {DEMO_TITLE}".encode()
    try:
        with open(out / "report.md", "rb") as fh:
            return fh.read(len(heading)) == heading
    except OSError:
        return False


def check_demo_folder(out: Path) -> None:
    """``demo --out OUT`` fills a folder of its own: OUT is new, empty or an earlier demo's
    (:func:`is_demo_folder`), and not the current folder or one above it (OUT.mp4 goes beside OUT)."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} is a file: the demo writes a folder")
    here = _resolve(Path.cwd(), "the current folder")
    top = _resolve(out, "--out")
    if top == here or top in here.parents:
        raise OutputError(f"--out {out} is this folder or one above it: the demo writes its own folder "
                          f"(and OUT.mp4 beside it); give a new folder name")
    if out.is_dir() and any(out.iterdir()) and not is_demo_folder(out):
        raise OutputError(f"--out {out} holds files an earlier demo did not write, which it would "
                          f"replace: give a new folder name")
