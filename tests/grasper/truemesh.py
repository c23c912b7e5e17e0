"""Library records built from the TRUE meshes of simulator objects: unit tests and development only.

A taught record comes from a demonstration (``demograsp teach``); these come straight from
the object's visual mesh, so they measure the grasper's matching in isolation and must
never feed a benchmark's headline figure (issue 9). Each record gets two synthetic grasps
in the object frame: from above and from the side, closing across the object's narrowest
horizontal width, with the pads at the height the HSR gripper model puts them.
"""

from __future__ import annotations

import numpy as np

from demograsp.geometry import frame_from_axes
from demograsp.hsr.gripper import approach_opening, palm_to_pad_depth

__all__ = ["true_mesh_record", "true_mesh_records", "mesh_grasps"]

_PNG_1X1 = (
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x02\x00\x00\x00\x90wS\xde\x00\x00"
    b"\x00\x0cIDATx\x9cc\xf8\xcf\xc0\x00\x00\x03\x01\x01\x00\xc9\xfe\x92\xef\x00\x00\x00\x00IEND\xaeB`\x82"
)


def _narrow_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Major and minor horizontal axes (the minor one across the least width) and both widths."""
    angles = np.radians(np.arange(0.0, 180.0, 2.0))
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    s = points[:, :2] @ directions.T
    widths = s.max(axis=0) - s.min(axis=0)
    k = int(np.argmin(widths))
    minor = np.append(directions[k], 0.0)
    major = np.array([-minor[1], minor[0], 0.0])
    return major, minor, float(np.ptp(points @ major)), float(widths[k])


def mesh_grasps(points: np.ndarray, hand) -> list:
    """A top and a side grasp (library ``Grasp`` values) of an object standing on z = 0 in its frame."""
    from library.record import Grasp

    major, minor, _, narrow = _narrow_axes(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2
    height = float(hi[2] - lo[2])
    opening = approach_opening(narrow) or approach_opening(0.08)
    depth = palm_to_pad_depth(min(narrow, opening))
    grasps = []
    # From above: pads a little below the top (at most half-way down), fingertips clear of the table.
    pinch_z = max(hi[2] - min(0.03, height / 2), lo[2] + height / 2, lo[2] + 0.026)
    top = frame_from_axes([0.0, 0.0, -1.0], minor, [centre[0], centre[1], pinch_z + depth])
    grasps.append(Grasp(top, opening, "top", hand))
    # From the side, along the major axis, at half height.
    side_at = centre - major * (np.ptp(points @ major) / 2 - 0.015) + np.array([0.0, 0.0, 0.0])
    side_at[2] = lo[2] + max(height / 2, 0.035)
    side = frame_from_axes(major, minor, side_at - major * depth)
    grasps.append(Grasp(side, opening, "side", hand))
    return grasps


def _stick_hand():
    from library.record import Hand

    keypoints = np.zeros((21, 3))
    keypoints[:, 2] = np.linspace(0.0, 0.1, 21)
    vertices = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    return Hand({"scale": np.ones(1)}, keypoints, vertices, np.array([[0, 1, 2]]))


def _colours(spec, points: np.ndarray, normals: np.ndarray, views: int = 10) -> np.ndarray:
    """The colour the sim's camera sees at each surface point: the object rendered alone from
    ``views`` directions around it, each point coloured from the view that faces it most."""
    import pybullet as p

    from demograsp.camera import CameraIntrinsics, look_at, project
    from sim.world.objects import load_object
    from sim.world.render import render

    client = p.connect(p.DIRECT)
    try:
        load_object(client, spec, np.eye(4))
        centre = (points.min(axis=0) + points.max(axis=0)) / 2
        k = CameraIntrinsics.from_fov(320, 240, 50.0)
        best = np.full(len(points), -np.inf)
        colours = np.full((len(points), 3), 128, dtype=np.uint8)
        golden = np.pi * (3.0 - np.sqrt(5.0))
        for i in range(views):
            z = 0.9 - 1.5 * i / max(1, views - 1)  # mostly from above, as a table camera sees it
            r = np.sqrt(1 - z * z)
            eye = centre + 0.5 * np.array([r * np.cos(golden * i), r * np.sin(golden * i), z])
            T = look_at(eye, centre, (0.0, 0.0, 1.0) if abs(z) < 0.95 else (1.0, 0.0, 0.0))
            frame = render(client, T, k)
            cam = (points - T[:3, 3]) @ T[:3, :3]
            uv = np.rint(project(cam, k)).astype(int)
            ok = (uv[:, 0] >= 0) & (uv[:, 0] < k.width) & (uv[:, 1] >= 0) & (uv[:, 1] < k.height)
            facing = -(normals @ T[:3, :3])[:, 2] / 1.0
            depth = np.zeros(len(points))
            depth[ok] = frame.depth_m[uv[ok, 1], uv[ok, 0]]
            seen = ok & (np.abs(depth - cam[:, 2]) < 0.004) & (facing > best)
            colours[seen] = frame.rgb[uv[seen, 1], uv[seen, 0]]
            best[seen] = facing[seen]
        return colours
    finally:
        p.disconnect(client)


def true_mesh_record(name: str, object_dirs=(), points: int = 3000, seed: int = 0, colours: bool = True):
    """The library ``Record`` of a simulator object (built-in or from ``object_dirs``) from its true mesh.

    With ``colours`` each point gets the colour the sim's camera sees there (rendered views).
    """
    import trimesh

    from library.record import Geometry, Record
    from sim.world.objects import object_mesh, resolve_object

    spec = resolve_object(name, object_dirs)
    mesh = object_mesh(spec)
    rng = np.random.default_rng(seed)
    samples, faces = trimesh.sample.sample_surface_even(mesh, points, seed=int(rng.integers(1 << 31)))
    samples = np.asarray(samples, dtype=np.float64)
    normals = np.asarray(mesh.face_normals[faces], dtype=np.float64)
    rgb = _colours(spec, samples, normals) if colours else None
    if len(mesh.faces) > 20000:
        mesh = mesh.simplify_quadric_decimation(face_count=20000)
    geometry = Geometry(np.asarray(mesh.vertices), np.asarray(mesh.faces), samples, normals, colors=rgb)
    return Record(
        name,
        geometry,
        tuple(mesh_grasps(np.asarray(samples), _stick_hand())),
        _PNG_1X1,
        notes="true-mesh record (tests/grasper/truemesh.py): unit tests and development only",
        provenance={"source": "true mesh", "headline": False},
    )


def true_mesh_records(names, object_dirs=(), points: int = 3000) -> list:
    return [true_mesh_record(n, object_dirs, points, seed=i) for i, n in enumerate(names)]
