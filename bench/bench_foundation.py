"""Foundation benchmarks: retargeting, kinematic playback, rendering, and the demo's wall time."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import best_of

import simglove  # noqa: F401  (selects the headless GL backend before mujoco is imported)


def run() -> list[dict]:
    import mujoco  # after simglove, which selects the headless GL backend

    from simglove.body import humanoid_for
    from simglove.body.retarget import retarget
    from simglove.motion.gait import builtin_walk
    from simglove.render import make_renderer, render_rgb
    from simglove.sim.kinematic import play_kinematic

    m = builtin_walk(duration=20.0)
    h, roles = humanoid_for(m)
    t_rt = best_of(lambda: retarget(m, h, roles, ground=False))
    tr = retarget(m, h, roles)
    t_kin = best_of(lambda: play_kinematic(h, tr))
    rows = [
        {"name": "retarget (20 s walk)", "value": m.n_frames / t_rt, "unit": "frames/s", "target": ""},
        {"name": "kinematic playback", "value": m.n_frames / t_kin, "unit": "frames/s", "target": ""},
    ]
    model = h.model
    data = mujoco.MjData(model)
    r = make_renderer(model, 640, 480)
    n = 120
    for shadows in (False, True):
        def frames(shadows: bool = shadows) -> None:
            for i in range(n):
                data.qpos[:] = tr.qpos[i]
                mujoco.mj_forward(model, data)
                render_rgb(r, data, "track", shadows=shadows)
        dt = best_of(frames, 2)
        rows.append({"name": f"render 640x480, shadows {'on' if shadows else 'off'}",
                     "value": n / dt, "unit": "fps", "target": ">= 60" if not shadows else ""})
    r.close()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "simglove.cli", "demo", "--out", str(Path(tmp))],
                       check=True, capture_output=True)
        rows.append({"name": "simglove demo (wall)", "value": time.perf_counter() - t0, "unit": "s",
                     "target": "<= 60"})
    return rows


if __name__ == "__main__":
    from _cli import parse_args

    parse_args(__doc__)
    for row in run():
        print(row)
