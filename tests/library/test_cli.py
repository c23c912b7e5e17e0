"""``demograsp library ...`` commands: tables, --json, exit codes, add from a record folder, export."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from demograsp.cli import main
from demograsp.errors import InputError, NotFoundError
from library.record_codec import write_record_dir

REPO = Path(__file__).resolve().parents[2]


def _run(capsys, *argv):
    code = main(["library", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_add_list_show_log_diff_remove_rollback_checkout(tmp_path, make_record, make_grasp, capsys):
    lib = ["--library", str(tmp_path / "lib")]
    write_record_dir(make_record("mug", 1, n_grasps=2), tmp_path / "rec_mug")
    write_record_dir(make_record("drill", 2), tmp_path / "rec_drill")
    code, out, _ = _run(capsys, "add", str(tmp_path / "rec_mug"), *lib)
    assert code == 0 and "version 1" in out and "add mug" in out
    code, out, _ = _run(capsys, "add", str(tmp_path / "rec_drill"), *lib, "--json")
    assert code == 0 and json.loads(out)["version"]["number"] == 2
    code, out, _ = _run(capsys, "add", str(tmp_path / "rec_drill"), *lib)
    assert code == 0 and "nothing changed" in out
    code, out, _ = _run(capsys, "list", *lib)
    assert code == 0 and "2 objects" in out and "mug" in out and "drill" in out
    doc = json.loads(_run(capsys, "list", *lib, "--json", "--version", "1")[1])
    assert [r["name"] for r in doc["records"]] == ["mug"] and doc["records"][0]["n_grasps"] == 2
    code, out, _ = _run(capsys, "show", "mug", *lib)
    assert code == 0 and "grasp 1: top" in out
    assert _run(capsys, "remove", "mug", *lib)[0] == 0
    code, out, _ = _run(capsys, "diff", "2", "3", *lib)
    assert "- mug" in out
    assert _run(capsys, "rollback", "2", *lib)[0] == 0
    log = json.loads(_run(capsys, "log", *lib, "--json")[1])["versions"]
    assert [v["op"] for v in log] == ["create", "add", "add", "remove", "rollback"]
    code, out, _ = _run(capsys, "checkout", "1", "--out", str(tmp_path / "co"), *lib, "--json")
    assert json.loads(out)["records"].keys() == {"mug"} and (tmp_path / "co" / "mug" / "record.json").is_file()
    assert _run(capsys, "verify", *lib)[0] == 0


def test_user_errors_exit_2_with_a_message(tmp_path, make_record, capsys):
    lib = ["--library", str(tmp_path / "lib")]
    code, _, err = _run(capsys, "list", *lib)
    assert code == 2 and "no library at" in err
    write_record_dir(make_record("mug", 1), tmp_path / "rec")
    _run(capsys, "add", str(tmp_path / "rec"), *lib)
    for argv, match in [
        (["show", "../../x"], "object name"),
        (["show", "nope"], "no object named 'nope'"),
        (["checkout", "9"], "version 9 does not exist"),
        (["add", str(tmp_path)], "no record.json"),
        (["diff", "0", "5"], "version 5 does not exist"),
    ]:
        code, _, err = _run(capsys, *argv, *lib)
        assert code == 2 and match in err and "Traceback" not in err


def test_version_arguments_are_strict_digits(tmp_path, make_record, capsys):
    lib = ["--library", str(tmp_path / "lib")]
    write_record_dir(make_record("mug", 1), tmp_path / "rec")
    _run(capsys, "add", str(tmp_path / "rec"), *lib)
    for argv in (
        ["checkout", "+1"],
        ["checkout", "01"],
        ["checkout", "1_0"],
        ["checkout", "\u0661"],
        ["checkout", " 1"],
        ["rollback", "99999999999999999999"],
        ["list", "--version", "-1"],
        ["diff", "0", "0x1"],
        ["show", "mug", "--version", "1.0"],
    ):
        with pytest.raises(SystemExit) as exit_:
            _run(capsys, *argv, *lib)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and "expected a version number" in err and "Traceback" not in err, argv
    assert _run(capsys, "checkout", "1", *lib)[0] == 0


def test_version_beyond_sqlite_integers_is_not_found(lib):
    with pytest.raises(NotFoundError, match=f"version {10**30} does not exist"):
        lib.checkout(10**30)
    with pytest.raises(InputError, match="expected a version number"):
        lib.version(True)


def test_export_glb_and_ply_load_in_trimesh(tmp_path, make_record, capsys):
    lib = ["--library", str(tmp_path / "lib")]
    write_record_dir(make_record("mug", 1, n_grasps=2), tmp_path / "rec")
    _run(capsys, "add", str(tmp_path / "rec"), *lib)
    assert _run(capsys, "export", "mug", "--format", "ply", "--out", str(tmp_path / "m.ply"), *lib)[0] == 0
    mesh = trimesh.load(tmp_path / "m.ply")
    assert len(mesh.faces) == 12 and mesh.is_watertight
    assert _run(capsys, "export", "mug", "--format", "glb", "--out", str(tmp_path / "m.glb"), *lib)[0] == 0
    scene = trimesh.load(tmp_path / "m.glb")
    assert {"object", "hand_0", "hand_1"} <= set(scene.geometry)


def test_real_command_subprocess(tmp_path, make_record):
    write_record_dir(make_record("mug", 1), tmp_path / "rec")
    cmd = [sys.executable, "-m", "demograsp.cli", "library"]
    add = subprocess.run(
        cmd + ["add", str(tmp_path / "rec"), "--library", str(tmp_path / "lib"), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert add.returncode == 0, add.stderr
    listed = subprocess.run(
        cmd + ["list", "--library", str(tmp_path / "lib"), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert json.loads(listed.stdout)["records"][0]["name"] == "mug"
