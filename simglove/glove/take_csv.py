"""CSV export and import of glove takes (columns and metadata line: docs/glove.md)."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from simglove.errors import InvalidTakeError, TakeFormatError
from simglove.files import atomic_write
from simglove.glove.source import FINGERS
from simglove.glove.take import FORMAT_VERSION, TAKE_KIND, GloveTake, _metadata


def csv_columns() -> list[str]:
    """CSV header: t, flex_<finger>, raw_<finger>, wrist_x..z, quat_w..z, tracked, buttons."""
    return [
        "t",
        *(f"flex_{f}" for f in FINGERS),
        *(f"raw_{f}" for f in FINGERS),
        "wrist_x", "wrist_y", "wrist_z",
        "quat_w", "quat_x", "quat_y", "quat_z",
        "tracked", "buttons",
    ]


def take_to_csv(take: GloveTake, path: str | os.PathLike[str]) -> Path:
    """Export as CSV: a ``# {json metadata}`` line, the header, a row per frame (exact floats)."""
    path = Path(path)
    buf = io.StringIO()
    buf.write("# " + json.dumps(_metadata(take)) + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_columns())
    for i in range(take.n_frames):
        w.writerow(
            [repr(float(take.t[i]))]
            + [repr(float(v)) for v in take.flex[i]]
            + [int(v) for v in take.flex_raw[i]]
            + [repr(float(v)) for v in take.wrist_pos[i]]
            + [repr(float(v)) for v in take.wrist_quat[i]]
            + [int(take.tracked[i]), int(take.buttons[i])]
        )
    atomic_write(path, buf.getvalue().encode("utf-8"))
    return path


def take_from_csv(path: str | os.PathLike[str]) -> GloveTake:
    """Read a CSV written by :func:`take_to_csv`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise TakeFormatError(f"{path}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise TakeFormatError(f"{path}: not a text CSV take (byte {err.start} is not UTF-8)") from None
    first, _, body = text.partition("\n")
    if not first.startswith("# "):
        raise TakeFormatError(f"{path}: first line must be '# {{json metadata}}'")
    try:
        meta = json.loads(first[2:])
    except json.JSONDecodeError as err:
        raise TakeFormatError(f"{path}: metadata line is not JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("kind") != TAKE_KIND:
        raise TakeFormatError(f"{path}: metadata kind must be {TAKE_KIND!r}")
    missing = [k for k in ("rate_hz", "calibration") if k not in meta]
    if missing:
        raise TakeFormatError(f"{path}: the metadata line lacks {' and '.join(missing)} (it needs kind, "
                              f"rate_hz and calibration; device, source and format_version are optional)")
    rows = list(csv.reader(io.StringIO(body)))
    if not rows or rows[0] != csv_columns():
        raise TakeFormatError(f"{path}: header must be {','.join(csv_columns())}")
    n_col = len(csv_columns())
    values: list[list[float]] = []
    for i, r in enumerate(rows[1:], start=3):  # line numbers: the metadata line, the header, then rows
        if not r:
            continue
        if len(r) != n_col:
            raise TakeFormatError(f"{path}: line {i} has {len(r)} cells, the header {n_col}")
        row = []
        for v in r:
            try:
                row.append(float(v))
            except ValueError:
                raise TakeFormatError(f"{path}: line {i}: non-numeric cell {v!r}") from None
        values.append(row)
    if not values:
        raise TakeFormatError(f"{path}: no frames (a header and no rows)")
    table = np.array(values, dtype=np.float64)
    if table.ndim != 2 or table.shape[1] != len(csv_columns()):
        raise TakeFormatError(f"{path}: every row needs {len(csv_columns())} cells")
    try:
        return GloveTake(
            t=table[:, 0], flex=table[:, 1:6], flex_raw=table[:, 6:11],
            wrist_pos=table[:, 11:14], wrist_quat=table[:, 14:18],
            tracked=table[:, 18], buttons=table[:, 19],
            rate_hz=meta["rate_hz"], device=meta.get("device", ""),
            calibration=meta["calibration"], source=meta.get("source", ""),
            format_version=meta.get("format_version", FORMAT_VERSION),
        )
    except (InvalidTakeError, TypeError, ValueError) as err:
        raise TakeFormatError(f"{path}: {err}") from None
