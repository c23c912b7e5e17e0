"""Typed config: every package's defaults in one dump, file overrides, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from demograsp.config import config_roots, load_config
from demograsp.errors import InputError


def test_every_package_registers_its_config():
    roots = config_roots()
    assert {"sim", "library"} <= set(roots)


def test_dump_prints_every_default_as_a_config_file_that_reads_back(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "demograsp.cli", "config", "dump"], capture_output=True, text=True, check=True
    ).stdout
    assert "[sim.grasping]" in out and "hold_s = 3.0" in out and "[library.remote]" in out
    path = tmp_path / "all.toml"
    path.write_text(out)
    for name, cls in config_roots().items():
        assert load_config(cls, name, path) == cls()  # the dump is exactly the defaults
    data = json.loads(
        subprocess.run(
            [sys.executable, "-m", "demograsp.cli", "config", "dump", "sim", "--format", "json"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    assert data["sim"]["physics"]["time_step_s"] == pytest.approx(1 / 240)


def test_a_file_overrides_and_mistakes_are_named(tmp_path, monkeypatch):
    from sim.config import SimConfig

    path = tmp_path / "c.toml"
    path.write_text("[sim.grasping]\nhold_s = 5.0\n")
    assert load_config(SimConfig, "sim", path).grasping.hold_s == 5.0
    monkeypatch.setenv("DEMOGRASP_CONFIG", str(path))
    assert load_config(SimConfig, "sim").grasping.hold_s == 5.0
    path.write_text("[sim.grasping]\nhold_sec = 5.0\n")
    with pytest.raises(InputError, match="sim.grasping.hold_sec: Extra inputs are not permitted"):
        load_config(SimConfig, "sim", path)
    path.write_text("[sim.grasping]\nhold_s = -1\n")
    with pytest.raises(InputError, match="sim.grasping.hold_s"):
        load_config(SimConfig, "sim", path)
    path.write_text("[sim")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(SimConfig, "sim", path)
    with pytest.raises(InputError, match="no such file"):
        load_config(SimConfig, "sim", tmp_path / "none.toml")
