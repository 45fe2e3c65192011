"""Writing files so that a crash never leaves half of one: :func:`atomic_write` (a fsynced temporary
file in the same folder, then a rename), with the permissions the user's umask gives."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from simglove.errors import OutputError


def _umask() -> int:
    """The process's umask: from /proc on Linux (reading it by setting it changes, for that moment,
    the mode of files other threads create), else by setting it to 0o077 and putting it back."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a fsynced temporary file and ``os.replace``.

    Raises:
        OutputError: the file or its folder cannot be written (the message names the path and why);
            nothing is left behind.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            # mkstemp's 0600 would hide the file from the user's group; a disk without modes keeps its own.
            with contextlib.suppress(OSError):
                os.fchmod(fh.fileno(), 0o666 & ~_umask())
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
