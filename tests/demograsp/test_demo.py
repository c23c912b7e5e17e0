"""`demograsp demo` (make demo) runs the whole system end to end and writes its report, images and demo folder."""

from __future__ import annotations

import json
import subprocess
import sys

from PIL import Image


def test_demo_writes_report_images_and_demonstration(tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(out), "--trials", "1", "--frames", "80"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert "mean" in run.stdout and "report.html" in run.stdout
    report = json.loads((out / "report.json").read_text())
    assert {o["name"] for o in report["scene"]["objects"]} == {"block", "duck", "lego", "mug"}
    assert report["demonstration"]["frames_written"] == 80
    taught = report["taught"]["summary"]
    assert taught["version"] == 1 and taught["mask_source"] == "segmenter"  # from the folder alone
    for method in ("demograsp", "oracle"):
        rows = report["trials"][method]["summary"]
        assert rows[-1]["object"] == "mean" and rows[0]["trials"] == 1
    for png in ("scene_rgb.png", "scene_depth.png", "scene_overlay.png", "demo_contact_sheet.png"):
        assert Image.open(out / png).size[0] > 100
    assert len(list((out / "demo_mug" / "color").glob("*.png"))) == 80
    assert (out / "teach_debug" / "index.html").is_file()
    assert "<table>" in (out / "report.html").read_text()


def test_demo_refuses_bad_counts_before_doing_anything(tmp_path):
    for flag in ("--trials", "--frames"):
        run = subprocess.run(
            [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(tmp_path / "d"), flag, "0"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert run.returncode == 2 and flag in run.stderr and "Traceback" not in run.stderr
        assert not (tmp_path / "d").exists()
