"""User mistakes on the sim commands: a clear message, exit status 2, no traceback, no hang."""

from __future__ import annotations

import subprocess
import sys

import pytest

CASES = [
    (["sim", "scene", "--objects", "teapot"], "teapot"),
    (["sim", "scene", "--objects", "mug,mug"], "mug"),
    (["sim", "scene", "--objects", "mug", "--area", "7"], "area"),
    (["sim", "evaluate", "--method", "oracle", "--objects", "teapot", "--trials", "1"], "teapot"),
    (["sim", "evaluate", "--trials", "1"], "needs records"),
    (["sim", "evaluate", "--trials", "0"], "--trials"),
    (["sim", "evaluate", "--method", "oracle", "--object-dir", "/nonexistent", "--trials", "1"], "no such folder"),
    (["sim", "serve", "--objects", "a,b,c,d,e,f,g"], "1 to 6"),
    (["sim", "serve", "--connect", "localhost"], "PROTO/ADDRESS"),
    (["sim", "record-demo", "--out", "{tmp}/d", "--fraction", "1.5"], "fraction"),
    (["sim", "record-demo", "--out", "{tmp}/d", "--grasp", "pinch"], "pinch"),
    (["sim", "record-demo", "--out", "{tmp}/d", "--frames", "0"], "frames"),
]


@pytest.mark.parametrize("argv, needle", CASES, ids=[" ".join(c[0][:3]) + f" {i}" for i, c in enumerate(CASES)])
def test_bad_input_is_a_clear_error(argv, needle, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    out = subprocess.run([sys.executable, "-m", "demograsp.cli", *argv], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert needle in out.stderr
    assert "Traceback" not in out.stderr


def test_unreadable_mesh_is_a_clear_error(tmp_path):
    obj = tmp_path / "objs" / "Broken"
    obj.mkdir(parents=True)
    (obj / "mesh.obj").write_text("this is not a mesh\n\x00\x01")
    (obj / "model.urdf").write_text(
        '<robot name="b"><link name="base"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" '
        'ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><mesh filename="mesh.obj"/></geometry></visual>'
        '<collision><geometry><mesh filename="mesh.obj"/></geometry></collision></link></robot>'
    )
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "sim",
            "scene",
            "--objects",
            "Broken",
            "--object-dir",
            str(tmp_path / "objs"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and "mesh.obj" in out.stderr and "Traceback" not in out.stderr
