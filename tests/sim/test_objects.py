"""Objects by name: built-ins at hand size, URDF folders with their own scales, clear errors."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest
import trimesh

from demograsp.errors import FormatError, NotFoundError
from sim.world.objects import (
    builtin_objects,
    folder_objects,
    load_object,
    object_colour,
    object_mesh,
    object_pose,
    resolve_object,
    set_object_pose,
)

HSR_MAX_OPENING_M = 0.135


def _pose(x, y, z, yaw):
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def test_builtins_load_and_have_graspable_size(client):
    specs = builtin_objects()
    assert len(specs) >= 4
    for name, spec in specs.items():
        assert spec.name == name and spec.source == "builtin" and spec.urdf_path.is_file()
        mesh = object_mesh(spec)
        extents = mesh.extents
        # hand size: 5-12 cm across, and some horizontal width the HSR gripper spans with room to spare
        assert 0.04 <= extents.max() <= 0.13, (name, extents)
        assert extents[:2].min() <= 0.11 < HSR_MAX_OPENING_M, (name, extents)
        assert mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-6), f"{name} should rest on its frame's z = 0"
        body = load_object(client, spec, _pose(0.3, -0.2, 0.5, 0.0))
        mass_kg, friction = p.getDynamicsInfo(body, -1, physicsClientId=client)[:2]
        assert 0.05 <= mass_kg <= 0.5 and friction >= 0.5, (name, mass_kg, friction)
        # physics sees the same size as the mesh (collision margin: a few mm)
        lo, hi = np.array(p.getAABB(body, -1, physicsClientId=client))
        np.testing.assert_allclose(hi - lo, extents, atol=0.01, err_msg=name)
        T = _pose(0.3, -0.2, 0.5, 0.7)
        set_object_pose(client, body, T)
        np.testing.assert_allclose(object_pose(client, body), T, atol=1e-6)


def test_object_pose_is_the_urdf_frame_not_the_centre_of_mass(client, ycb_dir):
    # GelatinBox's <inertial> origin is offset and rotated: PyBullet's base pose is not the URDF frame
    spec = folder_objects(ycb_dir)["YcbGelatinBox"]
    T = _pose(1.0, 0.1, 0.6, -1.2)
    body = load_object(client, spec, T)
    np.testing.assert_allclose(object_pose(client, body), T, atol=1e-6)
    com = np.array(p.getBasePositionAndOrientation(body, physicsClientId=client)[0])
    assert np.linalg.norm(com - T[:3, 3]) > 0.01


def test_folder_objects_list_every_model(ycb_dir):
    specs = folder_objects(ycb_dir)
    assert {"YcbPowerDrill", "YcbCrackerBox", "YcbMustardBottle", "YcbGelatinBox", "YcbFoamBrick"} <= set(specs)
    assert all(s.source == "folder" and s.global_scaling == 1.0 for s in specs.values())
    assert resolve_object("YcbBanana", [ycb_dir]) == specs["YcbBanana"]


def _urdf_scale(urdf_path) -> float:
    scale = ET.parse(urdf_path).getroot().find("link/visual/geometry/mesh").get("scale")
    return float(scale.split()[0])


@pytest.mark.parametrize("name", ["YcbMasterChefCan", "YcbGelatinBox", "YcbFoamBrick", "YcbTomatoSoupCan"])
def test_mesh_scale_comes_from_the_urdf(ycb_dir, name):
    # The shared README names GelatinBox and FoamBrick as the scaled ones; the URDFs on
    # disk scale MasterChefCan instead. The URDF is what counts.
    spec = folder_objects(ycb_dir)[name]
    raw = trimesh.load(str(ycb_dir / name / "textured_simple_reoriented.obj"), force="mesh", skip_materials=True)
    scale = _urdf_scale(spec.urdf_path)
    np.testing.assert_allclose(object_mesh(spec).extents, scale * raw.extents, rtol=1e-6)


def test_scaled_can_is_scaled_in_physics_too(client, ycb_dir):
    spec = folder_objects(ycb_dir)["YcbMasterChefCan"]
    assert _urdf_scale(spec.urdf_path) == pytest.approx(0.7)
    body = load_object(client, spec, np.eye(4))
    lo, hi = np.array(p.getAABB(body, -1, physicsClientId=client))
    # the raw can is 0.14 m tall; PyBullet's AABB adds a few mm of collision margin
    assert hi[2] - lo[2] == pytest.approx(0.7 * 0.14, abs=0.012)


def test_visual_origin_is_applied(ycb_dir):
    # MustardBottle's visual <origin rpy="0 0 1.57"> turns the mesh a quarter turn about z
    spec = folder_objects(ycb_dir)["YcbMustardBottle"]
    raw = trimesh.load(str(ycb_dir / "YcbMustardBottle" / "textured_simple_reoriented.obj"), force="mesh")
    np.testing.assert_allclose(object_mesh(spec).extents, raw.extents[[1, 0, 2]], atol=2e-3)


def test_untextured_folder_objects_get_distinct_colours(client, ycb_dir):
    specs = folder_objects(ycb_dir)
    for name in ["YcbCrackerBox", "YcbPowerDrill"]:
        body = load_object(client, specs[name], np.eye(4))
        rgba = p.getVisualShapeData(body, physicsClientId=client)[0][7]
        np.testing.assert_allclose(rgba, object_colour(name), atol=1e-6)
    colours = {object_colour(n) for n in specs}
    assert len(colours) == len(specs)


def test_unknown_object_lists_known_names(ycb_dir):
    with pytest.raises(NotFoundError, match=r"unknown object 'YcbMustard'.*Did you mean YcbMustardBottle") as info:
        resolve_object("YcbMustard", [ycb_dir])
    message = str(info.value)
    assert "mug" in message and "YcbPowerDrill" in message and "--object-dir" in message


def test_unknown_object_without_folders():
    with pytest.raises(NotFoundError, match=r"unknown object 'nope'.*built-in: .*mug"):
        resolve_object("nope")


def _bad_folder(root, mesh_text="this is not a mesh\n", urdf_text=None):
    folder = root / "Broken"
    folder.mkdir(parents=True)
    (folder / "broken.obj").write_text(mesh_text)
    (folder / "model.urdf").write_text(
        urdf_text
        or """<robot name="broken"><link name="base">
        <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
        <visual><geometry><mesh filename="broken.obj" scale="1 1 1"/></geometry></visual>
        <collision><geometry><mesh filename="broken.obj" scale="1 1 1"/></geometry></collision>
        </link></robot>"""
    )
    return root


def test_broken_mesh_gives_format_error_naming_the_file(client, tmp_path):
    spec = folder_objects(_bad_folder(tmp_path))["Broken"]
    with pytest.raises(FormatError, match=r"broken\.obj"):
        load_object(client, spec, np.eye(4))
    with pytest.raises(FormatError, match=r"broken\.obj"):
        object_mesh(spec)


def test_broken_urdf_gives_format_error_naming_the_file(client, tmp_path):
    spec = folder_objects(_bad_folder(tmp_path, urdf_text="<robot><link name='a'>"))["Broken"]
    with pytest.raises(FormatError, match=r"model\.urdf"):
        load_object(client, spec, np.eye(4))


def test_missing_mesh_gives_format_error(client, tmp_path):
    root = _bad_folder(tmp_path)
    (root / "Broken" / "broken.obj").unlink()
    with pytest.raises(FormatError, match=r"broken\.obj is missing"):
        load_object(client, folder_objects(root)["Broken"], np.eye(4))


def test_object_folder_must_exist_and_hold_objects(tmp_path):
    with pytest.raises(NotFoundError, match="does not exist"):
        folder_objects(tmp_path / "absent")
    with pytest.raises(NotFoundError, match="holds no objects"):
        folder_objects(tmp_path)


def test_builtin_urdfs_are_rewritten_when_the_cache_is_cleaned():
    spec = builtin_objects()["duck"]
    spec.urdf_path.unlink()
    assert builtin_objects()["duck"].urdf_path.is_file()
