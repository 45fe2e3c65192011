"""Benchmark of BVH parsing: a 10,000-frame, 31-joint clip (96 channels), text to Motion.

The clip is CMU's 07_01 with its frames tiled to 10,000 when the shared folder is present
(``SIMGLOVE_SHARED`` or ``../shared``), else a synthetic clip of the same shape. Timing is the best
of a few runs of :func:`simglove.motion.bvh.parse_bvh_text` (decoding, hierarchy, frames, Euler to
quaternions, Y-up to Z-up, Motion). Run ``python bench/bench_bvh.py``; ``run()`` returns the rows.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from simglove.motion.bvh import parse_bvh_text

N_FRAMES = 10_000
_REPO = Path(__file__).resolve().parents[1]


def _shared_clip() -> Path | None:
    shared = Path(os.environ.get("SIMGLOVE_SHARED", _REPO.parent / "shared"))
    path = shared / "mocap" / "07_01.bvh"
    return path if path.is_file() else None


def tiled_clip_text(path: Path, n: int = N_FRAMES) -> str:
    """``path``'s BVH text with its frame lines repeated to ``n`` frames (its line ends kept)."""
    text = path.read_text(encoding="utf-8")
    head, rest = text.split("Frame Time:", 1)
    ft_line, body = rest.split("\n", 1)
    rows = [r for r in body.splitlines() if r.strip()]
    rows = (rows * (n // len(rows) + 1))[:n]
    head = head[: head.index("Frames:")] + f"Frames: {n}\r\n"
    return head + "Frame Time:" + ft_line + "\n" + "\r\n".join(rows) + "\r\n"


def synthetic_clip_text(n: int = N_FRAMES, n_joints: int = 31, seed: int = 0) -> str:
    """A CMU-shaped clip: a root with 6 channels and ``n_joints - 1`` ZYX joints in chains of 5."""
    rng = np.random.default_rng(seed)
    lines = ["HIERARCHY", "ROOT Hips", "{", "\tOFFSET 0 0 0",
             "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"]
    depth = 1
    for j in range(1, n_joints):
        if (j - 1) % 5 == 0 and j > 1:
            lines += ["\t" * (depth - k) + "}" for k in range(1, depth)]
            depth = 1
        tab = "\t" * depth
        lines += [f"{tab}JOINT j{j}", f"{tab}{{", f"{tab}\tOFFSET 0 {rng.uniform(1, 5):.5f} 0",
                  f"{tab}\tCHANNELS 3 Zrotation Yrotation Xrotation"]
        depth += 1
    lines += ["\t" * (depth - k) + "}" for k in range(1, depth)] + ["}"]
    values = rng.uniform(-90, 90, (n, 3 + 3 * n_joints))
    rows = [" ".join(f"{v:.4f}" for v in r) for r in values.tolist()]
    return "\r\n".join([*lines, "MOTION", f"Frames: {n}", "Frame Time: .0083333", *rows, ""])


def _best(f: object, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return best


def clip_text() -> tuple[str, str]:
    """The benchmark clip's text and where it came from (``tiled CMU 07_01`` or ``synthetic``)."""
    clip = _shared_clip()
    if clip is not None:
        return tiled_clip_text(clip), "tiled CMU 07_01"
    return synthetic_clip_text(), "synthetic"


def run() -> list[dict]:
    text, _ = clip_text()
    res = parse_bvh_text(text)
    if res.motion.n_frames != N_FRAMES:
        raise RuntimeError(f"benchmark clip has {res.motion.n_frames} frames")
    seconds = _best(lambda: parse_bvh_text(text), 5)
    return [{"name": "BVH parse", "value": N_FRAMES / seconds, "unit": "frames/s",
             "target": ">= 50000"}]


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    print(f"# {N_FRAMES}-frame clip: {clip_text()[1]}")
    for row in run():
        print(f"{row['name']:<58} {row['value']:9.0f} {row['unit']:<3} (target {row['target']})")
