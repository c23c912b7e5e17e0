"""Every command answers --help at once (no heavy imports) and user mistakes exit 2 without a traceback."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from demograsp.cli import build_parser, main

HEAVY = ("numpy", "pybullet", "open3d", "torch", "zenoh", "trimesh", "scipy", "pydantic", "PIL")


def _all_commands(parser: argparse.ArgumentParser, prefix=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from _all_commands(sub, prefix + (name,))


def test_parser_builds_without_heavy_imports():
    code = (
        "import sys; from demograsp.cli import build_parser; build_parser(); "
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_every_subcommand_has_help(capsys):
    commands = list(_all_commands(build_parser()))
    for expected in [("teach",), ("teacher", "serve"), ("grasper", "serve"), ("sim", "serve"), ("library",)]:
        assert expected in commands
    for cmd in commands:
        with pytest.raises(SystemExit) as exc:
            main(list(cmd) + ["--help"])
        assert exc.value.code == 0, cmd
        assert "usage: demograsp" in capsys.readouterr().out


def test_console_script_help_runs():
    out = subprocess.run([sys.executable, "-m", "demograsp.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "sim" in out.stdout


def test_user_mistake_exits_2_without_traceback():
    out = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "sim", "serve", "--rate", "-1"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "--rate" in out.stderr and "Traceback" not in out.stderr


def test_a_missing_demonstration_folder_is_a_clear_error():
    out = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "teach", "/nonexistent/demo", "--name", "x"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and "does not exist" in out.stderr and "Traceback" not in out.stderr
