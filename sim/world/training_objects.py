"""Training shapes for the learned parts: never an evaluation object (SPEC "Honesty rules").

Two families, both at the sizes a hand holds (longest side 0.05-0.20 m):

- the 1,000 procedurally made objects shipped inside the pybullet package
  (``pybullet_data/random_urdfs/NNN/NNN.obj``, convex pieces), each turned to a seeded
  random orientation and rescaled;
- generated primitives (boxes, cylinders, spheres, capsules) written as OBJ meshes (with
  texture coordinates) by this module, deterministically, so their content hash is stable.

Every shape gets a derived URDF in the cache folder (as :mod:`sim.world.builtins` does:
upright frame at the bottom centre, plausible inertia); nothing in ``pybullet_data`` is
edited. :func:`training_split` writes the list down with each mesh's sha256 and a held-out
validation subset; the split file lives with the teacher (``teacher/data/split.json``) and a
test checks that no evaluation object's mesh is in it.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from demograsp.errors import FormatError
from sim.world.builtins import BuiltinObject, cache_dir, derived_urdf
from sim.world.spec import ObjectSpec, load_mesh_file

__all__ = [
    "SPLIT_FORMAT",
    "SPLIT_VERSION",
    "TrainingShape",
    "training_shapes",
    "shape_mesh_bytes",
    "mesh_sha256",
    "training_spec",
    "training_split",
    "evaluation_meshes",
    "read_split",
]

SPLIT_FORMAT = "demograsp-training-split"
SPLIT_VERSION = 1
RANDOM_URDF_COUNT = 1000
PRIMITIVE_KINDS = ("box", "cylinder", "sphere", "capsule")


@dataclass(frozen=True)
class TrainingShape:
    """One training shape.

    Attributes:
        name: unique name, e.g. ``random_urdf_042`` or ``capsule_007``.
        kind: ``random_urdf`` or a primitive kind.
        mesh: for ``random_urdf`` the mesh relative to ``pybullet_data``; else ``generated``.
        longest_side_m: the longest side of the shape's bounding box after scaling.
        rpy: orientation the mesh is turned to before it is set upright on its frame.
        params_m: a primitive's dimensions (box x, y, z; cylinder/capsule radius, length; sphere radius).
    """

    name: str
    kind: str
    mesh: str
    longest_side_m: float
    rpy: tuple[float, float, float]
    params_m: tuple[float, ...] = ()

    @classmethod
    def from_entry(cls, entry: dict) -> TrainingShape:
        """The shape of one entry of a split file's ``shapes``."""
        return cls(
            entry["name"],
            entry["kind"],
            entry["mesh"],
            entry["longest_side_m"],
            tuple(entry["rpy"]),
            tuple(entry["params_m"]),
        )


def _shape_rng(kind: str, index: int, seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, PRIMITIVE_KINDS.index(kind) + 1 if kind in PRIMITIVE_KINDS else 0, index])


def training_shapes(
    primitives_per_kind: int = 50, size_range_m: tuple[float, float] = (0.05, 0.20), seed: int = 0
) -> list[TrainingShape]:
    """Every training shape, deterministically from ``seed``: the random URDFs, then the primitives."""
    lo, hi = size_range_m
    shapes = []
    for i in range(RANDOM_URDF_COUNT):
        rng = _shape_rng("random_urdf", i, seed)
        rpy = tuple(float(v) for v in np.round(rng.uniform(-math.pi, math.pi, size=3), 4))
        shapes.append(
            TrainingShape(
                f"random_urdf_{i:03d}", "random_urdf", f"random_urdfs/{i:03d}/{i:03d}.obj", _round(rng, lo, hi), rpy
            )
        )
    for kind in PRIMITIVE_KINDS:
        for i in range(primitives_per_kind):
            rng = _shape_rng(kind, i, seed)
            params = _primitive_params(kind, rng, lo, hi)
            longest = max(_primitive_extents(kind, params))
            # Upright, or lying on a side (a cylinder on its flank), with a random yaw.
            tilt = float(rng.choice([0.0, math.pi / 2])) if kind != "sphere" else 0.0
            rpy = (round(tilt, 4), 0.0, round(float(rng.uniform(-math.pi, math.pi)), 4))
            shapes.append(TrainingShape(f"{kind}_{i:03d}", kind, "generated", round(longest, 4), rpy, params))
    return shapes


def _round(rng, lo, hi) -> float:
    return round(float(rng.uniform(lo, hi)), 4)


def _primitive_params(kind: str, rng: np.random.Generator, lo: float, hi: float) -> tuple[float, ...]:
    longest = float(rng.uniform(lo, hi))
    if kind == "box":
        sides = np.array([longest, longest * rng.uniform(0.25, 1.0), longest * rng.uniform(0.15, 1.0)])
        return tuple(float(v) for v in np.round(rng.permutation(sides), 4))
    if kind == "sphere":  # a hand holds balls up to about 12 cm across
        diameter = lo + (longest - lo) / (hi - lo) * (min(hi, 0.12) - lo)
        return (round(diameter / 2.0, 4),)
    radius = min(longest / 2.0, 0.06) * rng.uniform(0.3, 1.0)
    length = max(longest - (2 * radius if kind == "capsule" else 0.0), 0.01)
    return (round(float(radius), 4), round(float(length), 4))


def _primitive_extents(kind: str, params: tuple[float, ...]) -> tuple[float, ...]:
    if kind == "box":
        return params
    if kind == "sphere":
        return (2 * params[0],) * 3
    r, length = params
    return (2 * r, 2 * r, length + (2 * r if kind == "capsule" else 0.0))


def _lathe(profile: list[tuple[float, float]], sections: int = 32) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A solid of revolution about z from (radius, z) rows; cylindrical texture coordinates."""
    rows = len(profile)
    angles = np.linspace(0.0, 2 * math.pi, sections + 1)  # the seam column is doubled for the texture
    z_lo, z_hi = profile[0][1], profile[-1][1]
    vertices, uv = [], []
    for r, z in profile:
        for a in angles:
            vertices.append((r * math.cos(a), r * math.sin(a), z))
            uv.append((a / (2 * math.pi), (z - z_lo) / max(z_hi - z_lo, 1e-9)))
    faces = []
    cols = sections + 1
    for i in range(rows - 1):
        for j in range(sections):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j + 1, (i + 1) * cols + j
            faces += [(a, b, c), (a, c, d)]
    return np.array(vertices), np.array(uv), np.array(faces)


def _box_mesh(size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    half = np.asarray(size, dtype=float) / 2.0
    vertices, uv, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3  # u x v = +axis
            if sign < 0:
                u_axis, v_axis = v_axis, u_axis  # keep the winding outward
            base = len(vertices)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u_axis], p[v_axis] = sign * half[axis], du * half[u_axis], dv * half[v_axis]
                vertices.append(p)
                uv.append(((du + 1) / 2, (dv + 1) / 2))
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(vertices), np.array(uv), np.array(faces)


def _primitive_mesh(shape: TrainingShape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = shape.params_m
    if shape.kind == "box":
        return _box_mesh(p)
    if shape.kind == "cylinder":
        r, h = p
        return _lathe([(0.0, -h / 2), (r, -h / 2), (r, -h / 2), (r, h / 2), (r, h / 2), (0.0, h / 2)])
    cap_rows = 8
    r = p[0]
    half = 0.0 if shape.kind == "sphere" else p[1] / 2
    bottom = [(r * math.sin(t), -half - r * math.cos(t)) for t in np.linspace(0.0, math.pi / 2, cap_rows)]
    top = [(r * math.cos(t), half + r * math.sin(t)) for t in np.linspace(0.0, math.pi / 2, cap_rows)]
    return _lathe(bottom + top[(1 if half == 0.0 else 0) :])


def _obj_text(vertices: np.ndarray, uv: np.ndarray, faces: np.ndarray, name: str) -> str:
    lines = [f"# {name}: generated by demograsp sim/world/training_objects.py", f"o {name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def _data_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def shape_mesh_bytes(shape: TrainingShape) -> bytes:
    """The mesh file's content: the shipped OBJ of a random URDF, or the generated primitive's OBJ."""
    if shape.kind == "random_urdf":
        path = _data_dir() / shape.mesh
        try:
            return path.read_bytes()
        except OSError:
            raise FormatError(f"training shape {shape.name}: {path} is missing from pybullet_data") from None
    return _obj_text(*_primitive_mesh(shape), shape.name).encode("ascii")


def mesh_sha256(content: bytes) -> str:
    return hashlib.sha256(content).hexdigest()


def _write_if_changed(path: Path, data: bytes) -> None:
    if path.is_file() and path.read_bytes() == data:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")  # concurrent workers never read half a file
    tmp.write_bytes(data)
    os.replace(tmp, path)


def training_spec(shape: TrainingShape, rgba=(0.7, 0.7, 0.7, 1.0)) -> ObjectSpec:
    """Write the shape's derived URDF (and a primitive's OBJ) into the cache; returns its ObjectSpec."""
    folder = cache_dir() / "training_objects"
    if shape.kind == "random_urdf":
        mesh_path = _data_dir() / shape.mesh
    else:
        mesh_path = folder / "meshes" / f"{shape.name}.obj"
        _write_if_changed(mesh_path, shape_mesh_bytes(shape))
    raw = np.asarray(load_mesh_file(mesh_path).vertices)
    from demograsp.geometry import rpy_matrix

    extents = np.ptp(raw @ rpy_matrix(shape.rpy).T, axis=0)
    scale = shape.longest_side_m / float(extents.max())
    volume = float(np.prod(extents * scale))
    recipe = BuiltinObject(str(mesh_path), str(mesh_path), scale, shape.rpy, round(300.0 * volume + 0.02, 4), 0.9, rgba)
    path = folder / f"{shape.name}.urdf"
    _write_if_changed(path, derived_urdf(shape.name, recipe, Path("/")).encode())
    return ObjectSpec(shape.name, path, 1.0, "training")


def evaluation_meshes(object_dirs=()) -> dict[str, list[Path]]:
    """Every evaluation object's mesh files by object name: the built-ins' (in pybullet_data) and
    every ``*.obj`` of each object folder's objects (e.g. ../shared/objects/ycb).
    """
    from sim.world.builtins import BUILTIN_OBJECTS
    from sim.world.objects import folder_objects

    data = _data_dir()
    out = {
        name: [data / m for m in (recipe.visual_mesh, recipe.collision_mesh) if m is not None]
        for name, recipe in BUILTIN_OBJECTS.items()
    }
    for root in object_dirs:
        for name, spec in folder_objects(Path(root)).items():
            out[name] = sorted(spec.urdf_path.parent.glob("*.obj"))
    return out


def training_split(
    shapes: list[TrainingShape], object_dirs=(), validation_share: float = 0.1, seed: int = 0
) -> tuple[dict, list[str]]:
    """The split document: every training shape with its mesh sha256 and subset (train / val),
    and the evaluation objects excluded. A shape whose mesh equals an evaluation mesh is dropped.

    Returns:
        (split document, names of dropped shapes).
    """
    evaluation = evaluation_meshes(object_dirs)
    banned = {mesh_sha256(path.read_bytes()) for paths in evaluation.values() for path in paths}
    rng = np.random.default_rng(seed)
    val = set(rng.permutation(len(shapes))[: int(round(validation_share * len(shapes)))].tolist())
    entries, dropped = [], []
    for k, shape in enumerate(shapes):
        digest = mesh_sha256(shape_mesh_bytes(shape))
        if digest in banned:
            dropped.append(shape.name)
            continue
        entries.append({**asdict(shape), "sha256": digest, "subset": "val" if k in val else "train"})
    document = {
        "format": SPLIT_FORMAT,
        "format_version": SPLIT_VERSION,
        "seed": seed,
        "note": "training shapes of the learned parts; evaluation objects are never among them "
        "(tests/teacher/test_split.py compares mesh content hashes)",
        "evaluation_objects": sorted(evaluation),
        "shapes": entries,
    }
    return document, dropped


def read_split(path: Path, verify: bool = True) -> tuple[dict, list[TrainingShape]]:
    """Read a split file; with ``verify`` every shape's mesh must still hash to its recorded sha256.

    Raises:
        FormatError: not a split file, a newer version, or a mesh that changed.
    """
    import json

    try:
        document = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise FormatError(f"split file {path}: unreadable ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != SPLIT_FORMAT:
        raise FormatError(f"split file {path}: not a {SPLIT_FORMAT} file")
    if document.get("format_version", 0) > SPLIT_VERSION:
        raise FormatError(f"split file {path}: format_version {document['format_version']} is newer than this reads")
    shapes = []
    for entry in document["shapes"]:
        shape = TrainingShape.from_entry(entry)
        if verify and mesh_sha256(shape_mesh_bytes(shape)) != entry["sha256"]:
            raise FormatError(
                f"split file {path}: the mesh of {shape.name} no longer matches its sha256; "
                "regenerate the split (demograsp sim training-split)"
            )
        shapes.append(shape)
    return document, shapes
