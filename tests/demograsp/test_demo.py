"""`demograsp demo` (make demo) runs end to end and writes its report, images and demo folder."""

from __future__ import annotations

import json
import subprocess
import sys

from PIL import Image


def test_demo_writes_report_images_and_demonstration(tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "demo", "--out", str(out), "--trials", "1", "--frames", "4"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    assert "mean" in run.stdout and "report.html" in run.stdout
    report = json.loads((out / "report.json").read_text())
    assert {o["name"] for o in report["scene"]["objects"]} == {"block", "duck", "lego", "mug"}
    assert report["demonstration"]["frames_written"] == 4
    assert report["oracle_summary"][-1]["object"] == "mean"
    for png in ("scene_rgb.png", "scene_depth.png", "scene_overlay.png", "demo_contact_sheet.png"):
        assert Image.open(out / png).size[0] > 100
    assert len(list((out / "demo_mug" / "color").glob("*.png"))) == 4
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
