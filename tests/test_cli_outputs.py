"""Output paths on the command line: an output never replaces an input or an existing take, a folder
that is not there is named before any work, and what a take's suffix says is what it holds."""

from __future__ import annotations

from pathlib import Path

import pytest

from simglove.cli import main
from simglove.glove.take import load_take, save_take
from simglove.hand import synthesize_take


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A BVH clip, a take and a mapping, made once."""
    d = tmp_path_factory.mktemp("io")
    bvh, take, mapping = d / "walk.bvh", d / "hop.npz", d / "mapping.json"
    assert main(["play", "--motion", "builtin:walk?duration=2", "--out", str(bvh)]) == 0
    save_take(synthesize_take("hop", duration_s=2.0).take, take)
    assert main(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
                 "--out", str(mapping)]) == 0
    return {"bvh": bvh, "take": take, "mapping": mapping}


def _refused(argv: list[str], capsys, *needles: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("simglove: error:") and err.count("\n") == 1, err
    for n in needles:
        assert n in err, err
    return err


def test_an_output_that_is_an_input_is_refused_and_the_input_kept(files, capsys) -> None:
    bvh, take, mapping = files["bvh"], files["take"], files["mapping"]
    before = {p: p.read_bytes() for p in (bvh, take, mapping)}
    _refused(["play", "--motion", str(bvh), "--out", str(bvh)], capsys, "--out", "is the input --motion")
    _refused(["perform", "--mapping", str(mapping), "--glove", str(take), "--out", str(take)], capsys,
             "is the input --glove")
    _refused(["perform", "--mapping", str(mapping), "--glove", str(take), "--out", str(mapping)], capsys,
             "is the input --mapping")
    _refused(["capture", "--motion", str(bvh), "--glove", "virtual:mimic-walk", "--out", str(bvh)], capsys,
             "is the input --motion")
    _refused(["compare", "--motion", str(bvh), "--out", str(bvh), "--quiet"], capsys, "is the input --motion")
    _refused(["take", "export-csv", str(take), "--out", str(take)], capsys, "is the input PATH")
    # The same path given to two outputs, through another spelling of it.
    other = bvh.parent / "." / "m.json"
    _refused(["play", "--motion", str(bvh), "--metrics", str(other), "--out", str(bvh.parent / "m.json")],
             capsys, "are the same path")
    assert {p: p.read_bytes() for p in before} == before


def test_an_existing_take_is_never_replaced(files, tmp_path, capsys) -> None:
    take, mapping = files["take"], files["mapping"]
    kept = tmp_path / "kept.npz"
    save_take(synthesize_take("walk", duration_s=1.0).take, kept)
    data = kept.read_bytes()
    exists = "exists: a take is never overwritten"
    _refused(["hand", "--scenario", "walk", "--duration", "1", "--out", str(kept)], capsys, exists)
    _refused(["perform", "--mapping", str(mapping), "--glove", str(take), "--out", str(tmp_path / "e.bvh"),
              "--take-out", str(kept)], capsys, "--take-out", exists)
    _refused(["capture", "--motion", "builtin:walk", "--glove", "virtual:mimic-walk",
              "--out", str(tmp_path / "m.json"), "--take-out", str(kept)], capsys, exists)
    csv = kept.with_suffix(".csv")
    csv.write_text("hand-edited\n")
    _refused(["take", "export-csv", str(kept)], capsys, str(csv), exists)
    _refused(["take", "export-csv", str(kept), "--out", str(tmp_path / "x.txt")], capsys, "ends in .csv")
    assert kept.read_bytes() == data and csv.read_text() == "hand-edited\n"
    assert not (tmp_path / "e.bvh").exists() and not (tmp_path / "m.json").exists()


def test_output_folders_are_checked_before_any_work(files, tmp_path, capsys) -> None:
    missing = tmp_path / "nowhere" / "x.bvh"
    _refused(["perform", "--mapping", str(files["mapping"]), "--glove", "udp:0", "--seconds", "5",
              "--out", str(missing)], capsys, f"{missing.parent} does not exist (create it first)")
    _refused(["play", "--motion", str(files["bvh"]), "--render", str(tmp_path / "nope" / "v.mp4")], capsys,
             "does not exist (create it first)")
    _refused(["play", "--motion", str(files["bvh"]), "--metrics", str(tmp_path)], capsys, "is a folder")
    assert not (tmp_path / "nope").exists() and not missing.parent.exists()


def test_a_take_is_what_its_suffix_says(tmp_path, capsys) -> None:
    """``hand --out x.csv`` writes a CSV take (read back by the suffix); a CSV under an .npz name, or an
    empty file, is named as such, with no pickle advice."""
    csv = tmp_path / "walk.csv"
    assert main(["hand", "--scenario", "walk", "--duration", "1", "--out", str(csv)]) == 0
    assert csv.read_text().startswith("# {")
    back = load_take(csv)
    assert back.n_frames > 50
    disguised = tmp_path / "walk.npz"
    disguised.write_bytes(csv.read_bytes())
    err = _refused(["take", "info", str(disguised)], capsys, "it is a CSV take: name it .csv")
    assert "pickle" not in err
    (tmp_path / "empty.npz").write_bytes(b"")
    _refused(["take", "info", str(tmp_path / "empty.npz")], capsys, "it is an empty file")


def test_play_options_for_physics_need_the_physical_mode(files, capsys) -> None:
    _refused(["play", "--motion", str(files["bvh"]), "--balance"], capsys, "--balance is for physical",
             "--mode physical")
    _refused(["play", "--motion", str(files["bvh"]), "--assist", "off"], capsys, "--assist is for physical")
    assert main(["play", "--motion", str(files["bvh"]), "--mode", "physical", "--balance", "wrench",
                 "--seconds", "0.5", "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err  # --balance alone: the assist is off
    assert main(["play", "--motion", str(files["bvh"]), "--mode", "physical", "--balance", "wrench",
                 "--assist", "auto", "--seconds", "0.5", "--quiet"]) == 0
    assert "warning: --balance with the root assist on (auto)" in capsys.readouterr().err


def test_demo_does_not_replace_a_file_it_did_not_write(tmp_path, capsys) -> None:
    mine = tmp_path / "walk.mp4"
    mine.write_bytes(b"someone's video")
    _refused(["demo", "--out", str(tmp_path / "walk"), "--seconds", "2"], capsys,
             "is not a video simglove rendered", "choose another --out")
    assert mine.read_bytes() == b"someone's video" and not (tmp_path / "walk").exists()


def test_loading_a_bvh_says_its_unit_and_warns_at_a_height_no_person_has(files, capsys) -> None:
    assert main(["play", "--motion", str(files["bvh"]), "--seconds", "0.5"]) == 0
    err = capsys.readouterr().err
    assert "(inferred from its height), standing height 1.7" in err and "warning" not in err
    assert main(["play", "--motion", str(files["bvh"]), "--seconds", "0.5", "--unit", "m"]) == 0  # a cm file
    err = capsys.readouterr().err
    assert "unit m (as given), standing height 17" in err and "is not a person's" in err and "--unit" in err
    for spec in ("probe:turn", "builtin:walk?duration=1"):
        assert main(["play", "--motion", spec, "--seconds", "0.5", "--unit", "cm"]) == 0
        assert "the length unit cm is for BVH files" in capsys.readouterr().err


def test_perform_finds_the_base_motion_from_another_folder(files, tmp_path, monkeypatch, capsys) -> None:
    """The capture records its BVH by absolute path; an older mapping's relative one is looked for
    beside the mapping, and when it is nowhere the error names the mapping and --motion."""
    import json
    import shutil

    work = tmp_path / "capture_here"
    work.mkdir()
    shutil.copy(files["bvh"], work / "clip.bvh")
    monkeypatch.chdir(work)
    assert main(["capture", "--motion", "clip.bvh", "--glove", "virtual:mimic-walk", "--out", "m.json"]) == 0
    d = json.loads((work / "m.json").read_text())
    assert d["provenance"]["base_motion_spec"] == str(work / "clip.bvh")
    monkeypatch.chdir(tmp_path)
    args = ["perform", "--glove", str(files["take"]), "--out"]
    assert main(["perform", "--mapping", str(work / "m.json"), *args[1:], "a.bvh"]) == 0
    d["provenance"]["base_motion_spec"] = "clip.bvh"  # as captures before this recorded it
    (work / "old.json").write_text(json.dumps(d))
    assert main(["perform", "--mapping", str(work / "old.json"), *args[1:], "b.bvh"]) == 0
    (work / "clip.bvh").unlink()
    capsys.readouterr()
    _refused(["perform", "--mapping", str(work / "old.json"), *args[1:], "c.bvh"], capsys,
             "clip.bvh, is not there, nor beside", "pass --motion PATH")


def test_a_reader_that_goes_away_ends_the_command_quietly(files) -> None:
    """``simglove take info x | true``: a closed pipe is neither bad input nor a traceback (141, as a
    SIGPIPE death reads in a shell), and nothing is said on stderr; a run that can write says its
    summary and exits 0."""
    import os
    import subprocess
    import sys

    cmd = [sys.executable, "-c", "import sys; from simglove.cli import main; sys.exit(main(sys.argv[1:]))",
           "take", "info", str(files["take"])]
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first write
    try:
        gone = subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, timeout=120)
    finally:
        os.close(w)
    assert gone.returncode == 141 and gone.stderr == b""
    ok = subprocess.run(cmd, capture_output=True, timeout=120)
    assert ok.returncode == 0 and b"frames" in ok.stdout

def test_a_video_without_a_video_suffix_and_an_unknown_scenario_are_refused_first(files, capsys) -> None:
    _refused(["play", "--motion", str(files["bvh"]), "--render", str(files["bvh"].parent / "clip")], capsys,
             "a video's name ends in .mp4")
    _refused(["regress", "--scenarios", "walk,jump", "--no-physics"], capsys,
             "unknown regress scenario 'jump'", "walk")


def test_no_spelling_of_a_path_gets_an_input_or_a_take_overwritten(files, tmp_path, capsys) -> None:
    """``file:`` prefixes, the mapping's recorded base motion, hard links and symlinks are all the same
    file; an output that is an existing take is refused whatever command writes it."""
    import json
    import os
    import shutil

    take, mapping = files["take"], files["mapping"]
    clip = tmp_path / "clip.bvh"
    shutil.copy(files["bvh"], clip)
    m = json.loads(mapping.read_text())
    m["provenance"]["base_motion_spec"] = str(clip)
    mb = tmp_path / "mb.json"
    mb.write_text(json.dumps(m))
    before = {p: p.read_bytes() for p in (take, clip, mb)}
    _refused(["perform", "--mapping", str(mapping), "--glove", f"file:{take}", "--out", str(take)], capsys,
             "is the input --glove")
    _refused(["perform", "--mapping", str(mb), "--glove", "virtual:walk", "--out", str(clip)], capsys,
             f"is the input base motion {clip} (the one {mb} was captured with)")
    os.link(clip, tmp_path / "hard.bvh")
    _refused(["play", "--motion", str(clip), "--out", str(tmp_path / "hard.bvh")], capsys, "is the input")
    (tmp_path / "soft.bvh").symlink_to(clip)
    _refused(["play", "--motion", str(tmp_path / "soft.bvh"), "--out", str(clip)], capsys, "is the input")
    other_take = tmp_path / "other.npz"
    shutil.copy(take, other_take)
    _refused(["play", "--motion", str(clip), "--metrics", str(other_take)], capsys, "is a glove take")
    _refused(["live", "--mapping", str(mapping), "--glove", "virtual:walk", "--take-out", str(other_take)],
             capsys, f"--take-out {other_take} exists")
    assert {p: p.read_bytes() for p in before} == before


def test_odd_output_paths_are_refused_before_any_work(files, tmp_path, capsys) -> None:
    bvh = str(files["bvh"])
    _refused(["play", "--motion", bvh, "--out", ""], capsys, "--out is empty")
    _refused(["play", "--motion", bvh, "--out", str(tmp_path / "nodir" / ".." / "a.bvh")], capsys,
             "does not exist")
    loop = tmp_path / "loop.bvh"
    loop.symlink_to(loop)
    _refused(["play", "--motion", bvh, "--out", str(loop)], capsys, "cannot resolve the path")
    _refused(["compare", "--motion", bvh, "--report", str(tmp_path / "r.md"), "--plots",
              str(tmp_path / "r.md"), "--quiet"], capsys, "are the same path")
    _refused(["capture", "--motion", bvh, "--glove", "virtual:mimic-walk", "--out", str(tmp_path / "m.json"),
              "--plots", bvh], capsys, "--plots", "is the input --motion")
    assert not (tmp_path / "nodir").exists() and not (tmp_path / "r.md").exists()


def test_demo_writes_only_a_folder_of_its_own(tmp_path, monkeypatch, capsys) -> None:
    mine = tmp_path / "mine"
    (mine / "takes").mkdir(parents=True)
    (mine / "takes" / "hop.npz").write_bytes(b"a real take")
    _refused(["demo", "--out", str(mine), "--seconds", "2"], capsys, "an earlier demo did not write")
    monkeypatch.chdir(mine)
    _refused(["demo", "--out", ".", "--seconds", "2"], capsys, "is this folder or one above it")
    assert (mine / "takes" / "hop.npz").read_bytes() == b"a real take"


def test_a_csv_take_plays_live_as_an_npz_one_does(files, tmp_path) -> None:
    from simglove.glove.file import FileSource
    from simglove.glove.source import open_source

    csv = save_take(load_take(files["take"]), tmp_path / "t.csv")
    src = open_source(str(csv))
    assert isinstance(src, FileSource) and src.take.n_frames == load_take(files["take"]).n_frames


def test_review_cases_of_the_output_checks(files, tmp_path, monkeypatch, capsys) -> None:
    """What a review found the first checks got wrong: a take under another name is still a take (and
    an unrelated .npz is not one), an empty placeholder may become a take, the base motion found beside
    its mapping is protected, a folder moved with its clip still plays, a device name wins over a file
    of that name, and a namespace without a command is checked too."""
    import argparse
    import json
    import shutil

    import numpy as np

    from simglove.cli_mapping import _is_live
    from simglove.cli_paths import check_outputs, is_take_file

    bvh, take, mapping = files["bvh"], files["take"], files["mapping"]
    renamed = tmp_path / "hop.take"
    shutil.copy(take, renamed)
    arrays = tmp_path / "arrays.npz"
    np.savez(arrays, a=np.arange(3))
    assert is_take_file(renamed) and not is_take_file(arrays) and not is_take_file(bvh)
    _refused(["play", "--motion", str(bvh), "--metrics", str(renamed)], capsys, "is a glove take")
    assert main(["play", "--motion", str(bvh), "--seconds", "0.2", "--metrics", str(arrays)]) == 0
    placeholder = tmp_path / "placeholder.npz"
    placeholder.write_bytes(b"")
    assert main(["hand", "--scenario", "walk", "--seconds", "1", "--out", str(placeholder)]) == 0
    assert load_take(placeholder).n_frames > 50
    # A mapping whose base motion is a relative name, found beside it, from another folder.
    w = tmp_path / "w"
    w.mkdir()
    shutil.copy(bvh, w / "clip.bvh")
    m = json.loads(mapping.read_text())
    m["provenance"]["base_motion_spec"] = "clip.bvh"
    (w / "old.json").write_text(json.dumps(m))
    m["provenance"]["base_motion_spec"] = str(tmp_path / "elsewhere" / "clip.bvh")  # moved since
    (w / "moved.json").write_text(json.dumps(m))
    monkeypatch.chdir(tmp_path)
    clip = (w / "clip.bvh").read_bytes()
    capsys.readouterr()
    _refused(["perform", "--mapping", "w/old.json", "--glove", str(take), "--out", "w/clip.bvh"], capsys,
             "is the input base motion w/clip.bvh")
    assert (w / "clip.bvh").read_bytes() == clip
    assert main(["perform", "--mapping", "w/moved.json", "--glove", str(take), "--out", "e.bvh"]) == 0
    (tmp_path / "p5").write_text("not a take")
    assert _is_live("p5") and not _is_live(str(take))
    check_outputs(argparse.Namespace(out=str(tmp_path / "x.bvh")))  # no command: checked all the same


def test_plots_folders_are_created_with_their_parents(files, tmp_path, capsys) -> None:
    """The folder is made with its parents; a Fig. 5 and a Fig. 6 per mapped pair (the topology's six),
    drawn under a progress bar."""
    from simglove.mapping.topology import Topology

    figs = tmp_path / "a" / "figs"
    assert main(["capture", "--motion", str(files["bvh"]), "--glove", "virtual:mimic-walk",
                 "--out", str(tmp_path / "m.json"), "--plots", f"{figs}/"]) == 0
    names = {f"fig{n}-{f}-{j}.png".replace("_", "-") for n in (5, 6) for f, j in Topology.default().pairs}
    assert len(names) == 12 and {p.name for p in figs.glob("*.png")} == names
    out = capsys.readouterr()
    assert "capture figures" in out.err and "12 figures ->" in out.out


def test_the_demo_knows_its_own_folder_and_video(tmp_path) -> None:
    import numpy as np

    from simglove.cli_paths import check_demo_folder
    from simglove.demo import DEMO_MARKER, DEMO_TITLE
    from simglove.errors import OutputError
    from simglove.render import VideoWriter, is_simglove_video

    interrupted = tmp_path / "interrupted"  # a demo stopped before its report: its marker came first
    (interrupted / "takes").mkdir(parents=True)
    (interrupted / DEMO_MARKER).write_text("x")
    (interrupted / "mapping.json").write_text("{}")
    check_demo_folder(interrupted)
    (interrupted / DEMO_MARKER).unlink()
    with pytest.raises(OutputError, match="holds files an earlier demo did not write"):
        check_demo_folder(interrupted)
    (interrupted / "report.md").write_text(f"# {DEMO_TITLE}\n\n(a finished demo's report)\n")
    check_demo_folder(interrupted)  # a demo from before the marker: known by its report
    video = tmp_path / "v.mp4"
    with VideoWriter(video) as vw:
        for _ in range(3):
            vw.write(np.zeros((16, 16, 3), np.uint8))
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"someone's video")
    assert is_simglove_video(video) and not is_simglove_video(junk)
