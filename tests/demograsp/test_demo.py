"""`demograsp demo` (make demo) runs the whole system end to end and writes its report, images and demo folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from PIL import Image

from library.store import Library
from tests.processes import ctrl_c_after, still_running


def test_demo_teaches_its_objects_and_grasps_them_on_one_table(tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(out), "--objects", "mug,block"]
        + ["--trials", "1", "--frames", "80", "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    assert "mean" in run.stdout and "report.html" in run.stdout
    report = json.loads((out / "report.json").read_text())
    assert {o["name"] for o in report["scene"]["objects"]} == {"block", "duck", "lego", "mug"}
    taught = report["taught"]["objects"]
    assert set(taught) == {"mug", "block"} and report["library_version"] == 2
    for name, entry in taught.items():
        assert entry["teacher"]["mask_source"] == "segmenter"  # from the folder alone
        assert len(list((Path(entry["demo"]) / "color").glob("*.png"))) == 80
        assert Image.open(out / f"demo_{name}_contact_sheet.png").size[0] > 100
        assert (out / "teach_debug" / name / "index.html").is_file()
    for method in ("demograsp", "oracle"):
        trials = report["trials"][method]["trials"]
        assert [t["target"] for t in trials] == ["mug", "block"]
        assert all(sorted(t["objects"]) == ["block", "mug"] for t in trials)  # both on the table
        rows = report["trials"][method]["summary"]
        assert rows[-1]["object"] == "mean" and rows[0]["trials"] == 1
    for png in ("scene_rgb.png", "scene_depth.png", "scene_overlay.png"):
        assert Image.open(out / png).size[0] > 100
    # a picture of each grasp as the fingers close: every held object has one, a trial with no
    # grasp executed none (whether the grasper finds one depends on the teaching), the page shows them
    page = (out / "report.html").read_text()
    assert "<table>" in page
    pictures = {p.name for p in (out / "grasps").glob("*.png")}
    for t in report["trials"]["demograsp"]["trials"]:
        name = f"{t['target']}_seed{t['seed']}.png"
        if t["success"]:
            assert name in pictures and f"grasps/{name}" in page
        if t["planning_attempts"] == 0:
            assert name not in pictures and f"grasps/{name}" not in page
    assert pictures <= {f"{t['target']}_seed{t['seed']}.png" for t in report["trials"]["demograsp"]["trials"]}
    assert any(t["success"] for t in report["trials"]["demograsp"]["trials"])  # the demo grasps something


def test_demo_refuses_bad_counts_before_doing_anything(tmp_path):
    for flag, value in (("--trials", "0"), ("--frames", "0"), ("--workers", "0"), ("--objects", "mug,banana")):
        run = subprocess.run(
            [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(tmp_path / "d"), flag, value],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert run.returncode == 2 and flag in run.stderr and "Traceback" not in run.stderr
        assert not (tmp_path / "d").exists()


def test_an_object_that_cannot_be_taught_is_reported_and_the_next_one_is_still_tried(tmp_path):
    """A teacher configured never to see the object (every object too small) fails each teaching:
    the demo reports each object on its own line, goes on to the next, and ends with a clear error
    and no report or library version when none was taught."""
    config = tmp_path / "blind.toml"
    config.write_text("[teacher.fusion]\nmin_object_pixels = 1000000000\n")
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(out), "--objects", "mug,block", "--frames", "6"],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "DEMOGRASP_CONFIG": str(config)},
    )
    err = run.stderr
    assert run.returncode == 2 and "Traceback" not in err, err[-2000:]
    for name in ("mug", "block"):
        assert f"demo: 2/3 {name} was not taught" in err and "never separated from the hand" in err
    assert "no object could be taught" in err
    assert not (out / "report.json").exists()
    if (out / "library" / "library.json").exists():
        with Library(out / "library", create=False) as library:
            assert library.head_number() <= 0


def test_ctrl_c_while_teaching_stops_the_demo_and_everything_it_started(tmp_path):
    """Ctrl-C in a terminal is SIGINT to the whole foreground process group: here the demo and the
    `demograsp teach` it runs. The demo says so in one line and exits 130; nothing it started
    runs on, and no report or library version is left half-made. (Ctrl-C once the services run
    is tested on the services themselves: tests/sim/test_evaluation.py.)"""
    out = tmp_path / "demo"
    code, err, group = ctrl_c_after(
        [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(out), "--objects", "mug", "--frames", "80"],
        "mug: teaching",
        3.0,  # `demograsp teach` is under way
        timeout_s=300,
    )
    assert code == 130
    assert "interrupted" in err and "Traceback" not in err, err[-2000:]
    assert not still_running([group], group=True), "a process the demo started still runs after Ctrl-C"
    assert not (out / "report.json").exists()
    if (out / "library" / "library.json").exists():  # the teacher had opened it
        with Library(out / "library", create=False) as library:
            assert library.head_number() <= 0, "an interrupted teaching left a version"
