"""The README's Python example runs as printed and writes what it says."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

from simglove.mapping.model import load_mapping
from simglove.motion.bvh import read_bvh

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_section_code() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "the README's Python section has one python block"
    return blocks[0]


def test_the_readme_python_example_runs(tmp_path, monkeypatch, capsys) -> None:
    code = _python_section_code()
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    assert re.fullmatch(r"\d+\.\d s, fell: False, skate \d+\.\d\d mm/frame\n", out), out
    assert load_mapping(tmp_path / "walk.json").topology.pairs[0] == ("index", "left_hip_flex")
    edited = read_bvh(tmp_path / "zigzag.bvh").motion
    assert edited.n_frames > 5 * 60  # the 6 s zigzag, less the mapper's delay
