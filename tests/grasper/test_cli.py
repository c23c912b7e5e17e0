"""``demograsp grasper query`` in its own process, ``sim scene --save-frame``, and user mistakes (exit 2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from demograsp.protocol import SceneFrame

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _cli(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "demograsp.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout,
    )


def test_save_frame_writes_the_message_and_its_ground_truth(tmp_path):
    path = tmp_path / "scene.frame"
    out = _cli("sim", "scene", "--objects", "mug,block", "--seed", "5", "--save-frame", path, "--json")
    assert out.returncode == 0, out.stderr
    frame = SceneFrame.from_bytes(path.read_bytes())  # the exact scene_frame message bytes
    assert frame.camera_id == "head" and frame.rgb.shape == (480, 640, 3)
    gt = json.loads((tmp_path / "scene.frame.gt.json").read_text())
    assert np.allclose(np.reshape(gt["T_base_camera"], (4, 4)), frame.T_base_camera)
    assert {o["name"] for o in gt["objects"]} == {"mug", "block"}
    settled = {o["name"]: o["T_world_object"] for o in json.loads(out.stdout)["objects"]}
    for o in gt["objects"]:  # the base is at the world origin: base frame = world frame here
        assert np.allclose(np.reshape(o["T_base_object"], (4, 4)), settled[o["name"]], atol=1e-3)


def test_query_with_a_local_library_prints_a_table_and_json(records, shots, tmp_path):
    from library.store import Library

    root = tmp_path / "lib"
    with Library(root) as library:
        library.add(records["mug"])
        library.add(records["lego"])
    frame = tmp_path / "all.frame"
    frame.write_bytes(shots["all"].frame.to_bytes())
    config = tmp_path / "grasper.toml"
    config.write_text("[grasper.choose]\nik_checks = 0\n")
    table = _cli("grasper", "query", "--frame", frame, "--library", root, "--config", config)
    assert table.returncode == 0, table.stderr
    assert "library version 2" in table.stdout and "mug" in table.stdout and "lego" in table.stdout
    assert "duck" not in table.stdout  # not taught: not found
    answer = json.loads(
        _cli(
            "grasper", "query", "--frame", frame, "--library", root, "--config", config, "--target", "lego", "--json"
        ).stdout
    )
    assert answer["objects"] and {o["name"] for o in answer["objects"]} == {"lego"}


def test_user_mistakes_exit_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.frame"
    bad.write_bytes(b"not a frame")
    cases = [
        (("grasper", "query", "--frame", tmp_path / "missing.frame", "--library", tmp_path), "no such file"),
        (("grasper", "query", "--frame", bad, "--library", tmp_path), "not a scene_frame"),
        (("grasper", "query", "--frame", bad, "--library", tmp_path / "nolib"), "no such"),
        (("grasper", "query", "--frame", bad, "--target", "a/b", "--library", tmp_path), "zenoh key token"),
        (("grasper", "serve", "--library", tmp_path / "nolib", "--frames", "-1"), "--frames"),
    ]
    for args, message in cases:
        out = _cli(*args, timeout=120)
        assert out.returncode == 2, (args, out.stderr)
        assert message in out.stderr and "Traceback" not in out.stderr, (args, out.stderr)
