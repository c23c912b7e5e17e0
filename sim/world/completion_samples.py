"""Completion training data: partial object volumes of training shapes and their true occupancy.

Made by ``demograsp sim make-completion-data`` (:mod:`sim.commands.completion_data`).

Shape completion learns from training shapes only (the split file's, never an evaluation
object). Each sample is a short demonstration of one training shape, cast with Open3D's
ray caster instead of rendered (hundreds of samples a minute on 2 cores): the shape in a
random orientation about 0.4-0.65 m before a static camera, held by the articulated hand
(:mod:`demograsp.hand`, a random size and posture, its palm on a random spot of the
surface), a wall behind it or nothing, turned about the camera's vertical axis (tilted up
to ``axis_tilt_deg``, wobbling per view) through a share of a full turn drawn from
``fraction`` (the paper's partial demonstrations). Depth gets the sensor's noise; the
object's pixels next to the hand are eroded (segmentation is unsure there). The views
become the observation grid of :func:`demograsp.volume_grid.observe` and the true mesh
the target of :func:`demograsp.volume_grid.mesh_occupancy`, both around the observed
points (:func:`demograsp.volume_grid.grid_around`), exactly as the teacher builds its input.

Layout (format ``demograsp-completion-data``)::

    DIR/
      manifest.json    what was made: seed, split, counts, grid, config, timing
      train.npz        observed (N, 2, G, G, G) and occupancy (N, G, G, G), bit-packed,
      val.npz          plus shape (name per sample), fraction, views, voxel_m

Sample ``i`` of a subset draws from ``SeedSequence(seed, (subset, i))``, so the data does
not depend on ``--workers``. The folder is written as ``DIR.partial`` and renamed when complete.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pydantic import Field

from demograsp.config import Section

__all__ = ["CompletionDataConfig", "completion_sample", "make_completion_data"]

DATA_FORMAT = "demograsp-completion-data"
DATA_VERSION = 1
_SUBSETS = {"train": 0, "val": 1}


class CompletionDataConfig(Section):
    """How the partial demonstrations are drawn (metres, degrees).

    Attributes:
        grid: voxels per edge of the grid.
        distance_m: camera to the object's centre.
        image_scale: share of the HSR head camera's 640x480 the rays are cast at.
        full_turn_share: share of samples that see the whole turn; the rest draw ``fraction``.
        fraction: range of the share of a full turn the others see.
        views_per_turn: views of a full turn (a partial one gets its share, at least 3).
        axis_tilt_deg: the turning axis leans up to this from the camera's vertical.
        wobble_deg: each view tilts up to this about a random axis.
        wall_share: share of samples with a wall behind the object (the rest: no reading there).
        wall_gap_m: the wall's distance behind the object.
        hand_scale: range of the hand's size against the adult hand model.
        flexion: range of each finger joint, as a share of its limits.
        depth_noise_m: depth noise (1 sigma) at 0.5 m, growing with the square of the distance.
        erode_px: up to this many pixels of object next to the hand are dropped.
        max_depth_m: readings beyond this are dropped (as the teacher's fusion does).
    """

    grid: int = Field(32, ge=8, le=128)
    distance_m: tuple[float, float] = (0.4, 0.65)
    image_scale: float = Field(0.25, gt=0, le=1)
    full_turn_share: float = Field(0.3, ge=0, le=1)
    fraction: tuple[float, float] = (0.25, 1.0)
    views_per_turn: int = Field(36, ge=4)
    axis_tilt_deg: float = 12.0
    wobble_deg: float = 3.0
    wall_share: float = Field(0.6, ge=0, le=1)
    wall_gap_m: tuple[float, float] = (0.25, 0.9)
    hand_scale: tuple[float, float] = (0.85, 1.12)
    flexion: tuple[float, float] = (0.15, 0.75)
    depth_noise_m: float = 0.0015
    erode_px: int = Field(2, ge=0)
    max_depth_m: float = 1.5


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def _unit_perpendicular(n: np.ndarray, rng) -> np.ndarray:
    v = rng.normal(size=3)
    v -= n * (v @ n)
    return v / np.linalg.norm(v)


def _hand(vertices: np.ndarray, normals: np.ndarray, rng, cfg: CompletionDataConfig):
    """The hand mesh (model frame) with its palm on a random surface point, facing it."""
    from demograsp.hand.mesh import hand_mesh
    from demograsp.hand.model import ADULT_HAND, joint_limits

    geometry = ADULT_HAND.scaled(float(rng.uniform(*cfg.hand_scale)))
    q = {}
    for joint, (lo, hi) in joint_limits(geometry).items():
        share = rng.uniform(*cfg.flexion) if hi > lo else 0.0
        q[joint] = lo + share * (hi - lo) if lo >= 0 or hi <= 0 else share * (hi if rng.random() < 0.5 else lo)
    k = int(rng.integers(len(vertices)))
    p, n = vertices[k], normals[k]
    x = _unit_perpendicular(n, rng)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(n, x), n], axis=1)  # the palm faces -z: towards the object
    T[:3, 3] = p + n * (geometry.palm_thickness_m / 2 + 0.004) - x * geometry.palm_length_m / 2
    return hand_mesh(geometry, q, T, segments=10)


def completion_sample(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator, cfg=None) -> dict:
    """One partial demonstration of a mesh (object frame, metres) and its grids.

    Returns:
        {"observed": (2, G, G, G) float32, "occupancy": (G, G, G) bool, "box": GridBox,
        "fraction": share of the turn seen, "views": views cast, "surface_points": observed points,
        "depth_views": the DepthViews, "mesh_vertices": the mesh as placed} (all in the model
        frame: the first view's camera frame), or None when the object was hidden in every view.
    """
    import open3d as o3d
    import trimesh
    from scipy.ndimage import binary_dilation
    from scipy.spatial.transform import Rotation

    from demograsp.camera import HSR_HEAD_INTRINSICS
    from demograsp.volume_grid import DepthView, grid_around, mesh_occupancy, observe

    cfg = cfg or CompletionDataConfig()
    o3c = o3d.core
    v = np.asarray(vertices, dtype=np.float64)
    v = v - (v.min(axis=0) + v.max(axis=0)) / 2.0
    R = Rotation.random(random_state=int(rng.integers(2**31 - 1))).as_matrix()
    d = float(rng.uniform(*cfg.distance_m))
    centre = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), d])
    v_model = v @ R.T + centre
    mesh = trimesh.Trimesh(v_model, faces, process=False)
    points, face_index = trimesh.sample.sample_surface(mesh, 500, seed=int(rng.integers(2**31 - 1)))
    hand_v, hand_f = _hand(points, mesh.face_normals[face_index], rng, cfg)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3c.Tensor(v_model.astype(np.float32)), o3c.Tensor(np.asarray(faces, np.uint32)))
    scene.add_triangles(o3c.Tensor(hand_v.astype(np.float32)), o3c.Tensor(hand_f.astype(np.uint32)))
    if rng.random() < cfg.wall_share:
        z = d + rng.uniform(*cfg.wall_gap_m)
        wall = np.array([[-2, -2, z], [2, -2, z], [2, 2, z], [-2, 2, z]], np.float32)
        scene.add_triangles(o3c.Tensor(wall), o3c.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.uint32)))
    fraction = 1.0 if rng.random() < cfg.full_turn_share else float(rng.uniform(*cfg.fraction))
    count = max(3, int(round(cfg.views_per_turn * fraction)))
    intr = HSR_HEAD_INTRINSICS.scaled(cfg.image_scale)
    K = o3c.Tensor(intr.matrix(), o3c.float64)
    tilt = math.radians(cfg.axis_tilt_deg) * rng.uniform(0, 1)
    axis = _rotation(_unit_perpendicular(np.array([0.0, 1.0, 0.0]), rng), tilt) @ np.array([0.0, -1.0, 0.0])
    Tc, Tc_inv = np.eye(4), np.eye(4)
    Tc[:3, 3], Tc_inv[:3, 3] = centre, -centre
    views, surface = [], []
    for k in range(count):
        wobble = _rotation(rng.normal(size=3), math.radians(cfg.wobble_deg) * rng.uniform(0, 1))
        T = np.eye(4)
        T[:3, :3] = wobble @ _rotation(axis, 2 * math.pi * fraction * k / count) if k else np.eye(3)
        T_camera_model = Tc @ T @ Tc_inv
        rays = scene.create_rays_pinhole(K, o3c.Tensor(T_camera_model, o3c.float64), intr.width, intr.height)
        hit = scene.cast_rays(rays)
        t_hit = hit["t_hit"].numpy()
        ids = hit["geometry_ids"].numpy()
        r = rays.numpy()
        p_model = r[..., :3] + r[..., 3:] * np.where(np.isfinite(t_hit), t_hit, 0.0)[..., None]
        p_cam = p_model @ T_camera_model[:3, :3].T + T_camera_model[:3, 3]
        depth = np.where(np.isfinite(t_hit), p_cam[..., 2], 0.0)
        depth = depth + rng.normal(size=depth.shape) * cfg.depth_noise_m * (depth / 0.5) ** 2
        depth[(depth > cfg.max_depth_m) | (depth < 0)] = 0.0
        obj = (ids == 0) & (depth > 0)
        erode = int(rng.integers(0, cfg.erode_px + 1))
        if erode:
            obj &= ~binary_dilation(ids == 1, iterations=erode)
        rows, cols = np.nonzero(obj)
        z = depth[rows, cols]
        cam = np.stack([(cols + 0.5 - intr.cx) / intr.fx * z, (rows + 0.5 - intr.cy) / intr.fy * z, z], axis=1)
        inv = np.linalg.inv(T_camera_model)
        surface.append(cam @ inv[:3, :3].T + inv[:3, 3])
        views.append(DepthView(depth.astype(np.float32), T_camera_model, intr.fx, intr.fy, intr.cx, intr.cy))
    surface_points = np.concatenate(surface)
    if len(surface_points) < 50:
        return None
    box = grid_around(surface_points, cfg.grid)
    return {
        "observed": observe(box, surface_points, views),
        "occupancy": mesh_occupancy(v_model, faces, box, surface_samples=20000),
        "box": box,
        "fraction": fraction,
        "views": count,
        "surface_points": surface_points,
        "depth_views": views,
        "mesh_vertices": v_model,
    }


def _shape_mesh(entry: dict) -> tuple[np.ndarray, np.ndarray]:
    """A training shape's mesh at its size (metres), turned as the split says."""
    import io

    import trimesh

    from demograsp.geometry import rpy_matrix
    from sim.world.spec import load_mesh_file
    from sim.world.training_objects import TrainingShape, _data_dir, shape_mesh_bytes

    shape = TrainingShape.from_entry(entry)
    if shape.kind == "random_urdf":
        mesh = load_mesh_file(_data_dir() / shape.mesh)  # as the simulator loads it
    else:
        mesh = trimesh.load(io.BytesIO(shape_mesh_bytes(shape)), file_type="obj", force="mesh", skip_materials=True)
    v = np.asarray(mesh.vertices) @ rpy_matrix(shape.rpy).T
    v *= shape.longest_side_m / float(np.ptp(v, axis=0).max())
    return v, np.asarray(mesh.faces)


def _samples(job: dict) -> list[dict]:
    from demograsp.errors import FormatError

    cfg = CompletionDataConfig.model_validate(job["config"])
    out = []
    for index in job["indices"]:
        rng = np.random.default_rng(np.random.SeedSequence(job["seed"], spawn_key=(_SUBSETS[job["subset"]], index)))
        for _ in range(5):  # another shape when the drawn one was hidden or holds no triangles
            entry = job["shapes"][int(rng.integers(len(job["shapes"])))]
            try:
                vertices, faces = _shape_mesh(entry)
            except FormatError:  # random_urdf_168: an OBJ that trimesh reads as empty
                sample = None
                continue
            sample = completion_sample(vertices, faces, rng, cfg)
            if sample is not None:
                break
        out.append(
            {
                "observed": np.packbits(sample["observed"] > 0.5),
                "occupancy": np.packbits(sample["occupancy"]),
                "shape": entry["name"],
                "fraction": sample["fraction"],
                "views": sample["views"],
                "voxel_m": sample["box"].voxel_m,
            }
        )
    return out


def make_completion_data(
    out: Path,
    count: int,
    val_count: int,
    seed: int = 0,
    split_path: Path | None = None,
    workers: int = 1,
    config: CompletionDataConfig | None = None,
    progress=None,
) -> dict:
    """Make ``count`` training and ``val_count`` validation samples into ``out``; returns the manifest."""
    import hashlib
    import os
    import shutil
    import time
    from concurrent.futures import ProcessPoolExecutor

    from demograsp.errors import InputError
    from demograsp.progress import NullProgress
    from sim.commands.training_data import _default_object_dirs, _refuse_evaluation_meshes
    from sim.world.training_objects import read_split

    cfg = config or CompletionDataConfig()
    progress = progress if progress is not None else NullProgress()
    split_path = Path(split_path or Path(__file__).resolve().parents[2] / "teacher" / "data" / "split.json")
    if not split_path.is_file():
        raise InputError(f"--split {split_path}: no such file")
    if count < 1 or val_count < 0:
        raise InputError(f"--count {count} --val-count {val_count}: need at least one training sample")
    document, _ = read_split(split_path)
    _refuse_evaluation_meshes(document, _default_object_dirs([]))
    out = Path(out)
    if out.exists() and not (out / "manifest.json").is_file() and any(out.iterdir()):
        raise InputError(f"--out {out}: exists and is not completion data; choose a new folder")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    started = time.perf_counter()
    per_subset = {}
    chunk = 8
    with ProcessPoolExecutor(max(1, workers)) as pool:
        for subset, n in (("train", count), ("val", val_count)):
            shapes = [e for e in document["shapes"] if e["subset"] == subset]
            jobs = [
                {
                    "seed": seed,
                    "subset": subset,
                    "indices": list(range(a, min(a + chunk, n))),
                    "shapes": shapes,
                    "config": cfg.model_dump(mode="json"),
                }
                for a in range(0, n, chunk)
            ]
            samples = []
            for batch in pool.map(_samples, jobs):
                samples.extend(batch)
                progress.update(len(batch))
            if not samples:
                continue
            np.savez_compressed(
                partial / f"{subset}.npz",
                observed=np.stack([s["observed"] for s in samples]),
                occupancy=np.stack([s["occupancy"] for s in samples]),
                shape=np.array([s["shape"] for s in samples]),
                fraction=np.array([s["fraction"] for s in samples], np.float32),
                views=np.array([s["views"] for s in samples], np.int32),
                voxel_m=np.array([s["voxel_m"] for s in samples], np.float32),
            )
            per_subset[subset] = {
                "samples": len(samples),
                "shapes": len({s["shape"] for s in samples}),
                "mean_fraction": round(float(np.mean([s["fraction"] for s in samples])), 3),
                "mean_occupied_share": round(
                    float(np.mean([np.unpackbits(s["occupancy"]).mean() for s in samples])), 4
                ),
            }
    manifest = {
        "format": DATA_FORMAT,
        "format_version": DATA_VERSION,
        "seed": seed,
        "split": {"path": str(split_path), "sha256": hashlib.sha256(split_path.read_bytes()).hexdigest()},
        "grid": cfg.grid,
        "channels": ["surface", "free"],
        "subsets": per_subset,
        "config": cfg.model_dump(mode="json"),
        "seconds": round(time.perf_counter() - started, 1),
        "note": "training data: training shapes of the split, never an evaluation object",
    }
    (partial / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    shutil.rmtree(out, ignore_errors=True)
    os.replace(partial, out)
    return manifest
