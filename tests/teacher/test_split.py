"""The training split: no evaluation object's mesh (by content hash) is ever a training shape."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

SPLIT_PATH = Path(__file__).resolve().parents[2] / "teacher" / "data" / "split.json"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def evaluation_meshes_in(split: dict, meshes: dict[str, list[Path]]) -> list[str]:
    """'object: mesh' for every evaluation mesh whose content hash is a training shape's."""
    training = {entry["sha256"]: entry["name"] for entry in split["shapes"]}
    return [
        f"{name}: {path.name} = {training[sha256(path)]}"
        for name, paths in meshes.items()
        for path in paths
        if sha256(path) in training
    ]


@pytest.fixture(scope="module")
def split() -> dict:
    return json.loads(SPLIT_PATH.read_text())


@pytest.fixture(scope="module")
def builtin_meshes() -> dict[str, list[Path]]:
    import pybullet_data

    from sim.world.builtins import BUILTIN_OBJECTS

    data = Path(pybullet_data.getDataPath())
    return {
        name: [data / m for m in (recipe.visual_mesh, recipe.collision_mesh) if m is not None]
        for name, recipe in BUILTIN_OBJECTS.items()
    }


def test_no_builtin_object_mesh_is_a_training_shape(split, builtin_meshes):
    assert all(path.is_file() for paths in builtin_meshes.values() for path in paths)
    assert evaluation_meshes_in(split, builtin_meshes) == []
    assert set(builtin_meshes) <= set(split["evaluation_objects"])


@pytest.mark.shared
def test_no_ycb_mesh_is_a_training_shape(split, ycb_dir):
    meshes = {d.name: sorted(d.glob("*.obj")) for d in sorted(ycb_dir.iterdir()) if (d / "model.urdf").is_file()}
    assert len(meshes) >= 8 and all(meshes.values())
    assert evaluation_meshes_in(split, meshes) == []
    assert set(meshes) <= set(split["evaluation_objects"])


def test_the_check_catches_an_evaluation_mesh(split, builtin_meshes):
    duck = builtin_meshes["duck"][0]
    doctored = {"shapes": split["shapes"] + [{"name": "random_urdf_999b", "sha256": sha256(duck)}]}
    assert evaluation_meshes_in(doctored, builtin_meshes) == ["duck: duck.obj = random_urdf_999b"]


def test_the_split_is_what_the_meshes_are(split):
    """Every listed hash is the current content of its mesh, so the check above compares real files."""
    from sim.world.training_objects import read_split

    _, shapes = read_split(SPLIT_PATH, verify=True)  # raises FormatError on any changed mesh
    kinds = {shape.kind for shape in shapes}
    assert kinds == {"random_urdf", "box", "cylinder", "sphere", "capsule"}
    assert sum(shape.kind == "random_urdf" for shape in shapes) == 1000
    assert all(0.05 <= shape.longest_side_m <= 0.20 for shape in shapes)


def test_a_validation_subset_is_held_out(split):
    names = [entry["name"] for entry in split["shapes"]]
    assert len(names) == len(set(names))
    val = [entry for entry in split["shapes"] if entry["subset"] == "val"]
    assert {entry["subset"] for entry in split["shapes"]} == {"train", "val"}
    assert 0.05 * len(names) <= len(val) <= 0.2 * len(names)
    assert {entry["kind"] for entry in val} >= {"random_urdf", "box"}
