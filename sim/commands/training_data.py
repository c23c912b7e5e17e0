"""``demograsp sim make-training-data`` and ``demograsp sim training-split``: images for the learned parts.

Training data is rendered, never recorded from an evaluation object: a training shape
(:mod:`sim.world.training_objects`, listed in a split file) is held by a hand in a posed
grasp (:mod:`sim.demonstrator.hand_grasp`) with a drawn appearance (hand size and colours,
light, background: :mod:`sim.demonstrator.appearance`) and a random colour or texture, and
rendered in a few free poses before the camera. Layout (format ``demograsp-training-data``)::

    DIR/
      manifest.json         what was made: task, seed, split, counts, samples, config, time
      train/000000/ ...     one demonstration folder (docs/demonstration-folder.md) per posed
      val/000000/ ...       grasp: color/, depth/, gt/mask/, gt/info.json (shape, appearance, look)

Everything is seeded: sample ``i`` of a subset draws from ``SeedSequence(seed, (subset, i))``,
so the data does not depend on ``--workers``. The folder is written as ``DIR.partial`` and
renamed when complete.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

__all__ = ["add_training_data_command", "add_training_split_command", "make_training_data", "TASKS"]

DATA_FORMAT = "demograsp-training-data"
DATA_VERSION = 2  # 2: skin-coloured training objects (TrainingDataConfig.skin_object_probability)
# Tasks the data can be made for; the segmentation task needs colour, depth and gt masks.
TASKS = {"segmentation": "RGB-D frames with gt masks 0 background, 1 hand (with forearm), 2 object"}
_SUBSETS = {"train": 0, "val": 1}


def _sample_pose(rng, cfg, centre, height_m):
    """T_world_object of a free pose: at a drawn distance and offset from the camera, tilted and turned."""
    import numpy as np

    from demograsp.geometry import rotation_about, translation

    d = rng.uniform(*cfg.camera_distance_m)
    off = cfg.offset_fraction * d
    pivot = np.array([d, rng.uniform(-off, off), height_m + rng.uniform(-off, off) * 2.0 / 3.0])
    tilt = math.radians(cfg.tilt_deg)
    R = rotation_about("x", rng.uniform(-tilt, tilt)) @ rotation_about("y", rng.uniform(-tilt, tilt))
    return translation(pivot) @ R @ rotation_about("z", rng.uniform(0.0, 2.0 * math.pi)) @ translation(-centre)


def _object_colour(rng, cfg, appearance, app_cfg):
    """A training object's RGB: a random colour, or (``skin_object_probability``) a skin colour.

    Half the skin-coloured objects take the holding hand's own tone, the others any tone of
    the palette; each channel is then jittered, so the segmenter must tell hand from object
    by shape and depth where the colours agree.
    """
    import numpy as np

    from sim.demonstrator.appearance import skin_rgba
    from sim.demonstrator.textures import random_colour

    if rng.random() >= cfg.skin_object_probability:
        return random_colour(rng)
    tone = appearance.skin_tone if rng.random() < 0.5 else rng.uniform(0.0, 1.0)
    rgb = np.asarray(skin_rgba(tone, app_cfg.skin_palette)[:3])
    return np.clip(rgb + rng.uniform(-cfg.skin_object_jitter, cfg.skin_object_jitter, size=3), 0.0, 1.0)


def _session(job: dict) -> dict:
    """One sample: pose a grasp on a training shape and render its frames into a demonstration folder."""
    import time
    from dataclasses import asdict

    import numpy as np

    import demograsp
    from demograsp.camera import HSR_HEAD_INTRINSICS
    from demograsp.demo_folder import DemoFolderWriter
    from demograsp.errors import FormatError, UnreachableError
    from demograsp.grasp_kinds import GRASP_KINDS
    from sim.config import SimConfig
    from sim.demonstrator.appearance import draw_appearance
    from sim.demonstrator.stage import HeldObjectStage, ObjectLook
    from sim.demonstrator.textures import texture_image
    from sim.world.training_objects import TrainingShape, training_spec

    sim = SimConfig.model_validate(job["sim"])
    cfg = sim.demonstrator.training
    app_cfg = sim.demonstrator.appearance.model_copy(update={"background_weights": cfg.background_weights})
    rng = np.random.default_rng(np.random.SeedSequence(job["seed"], spawn_key=(_SUBSETS[job["subset"]], job["index"])))
    intrinsics = HSR_HEAD_INTRINSICS.scaled(job["image_scale"]) if job["image_scale"] != 1.0 else HSR_HEAD_INTRINSICS
    noise = sim.camera.noise.model_copy(update={"enabled": sim.camera.noise.enabled and job["depth_noise"]})
    shapes = [TrainingShape(**{**s, "rpy": tuple(s["rpy"]), "params_m": tuple(s["params_m"])}) for s in job["shapes"]]
    folder = Path(job["out"]) / job["subset"] / f"{job['index']:06d}"
    failures = []
    started = time.perf_counter()
    for attempt in range(len(shapes)):
        shape = shapes[attempt]
        grasp = str(rng.choice(GRASP_KINDS))
        appearance = draw_appearance(int(rng.integers(0, 2**31 - 1)), config=app_cfg)
        rgba = (*_object_colour(rng, cfg, appearance, app_cfg), 1.0)
        texture, pattern = None, ""
        if shape.kind != "random_urdf" and rng.random() < cfg.texture_probability:
            pattern, texture = texture_image(rng)
            rgba = (1.0, 1.0, 1.0, 1.0)
        look = ObjectLook(tuple(float(v) for v in rgba), texture, pattern)
        height = cfg.camera_height_m
        try:
            spec = training_spec(shape)
            stage = HeldObjectStage(spec, grasp, appearance, height, intrinsics, noise, app_cfg, look)
            with DemoFolderWriter(folder, intrinsics) as writer, stage:
                centre = (stage.mesh.bounds[0] + stage.mesh.bounds[1]) / 2.0
                poses, lights = [], []
                for k in range(job["frames"]):
                    T_world_object = _sample_pose(rng, cfg, centre, height)
                    stage.place(T_world_object)
                    # every frame its own light: the hand and background stay, the light changes
                    light = appearance if k == 0 else draw_appearance(int(rng.integers(0, 2**31 - 1)), config=app_cfg)
                    frame, mask = stage.render(rng, light.light())
                    writer.add_frame(frame.rgb, frame.depth_m, mask)
                    poses.append(stage.T_camera_world @ T_world_object)
                    lights.append(light.light())
                writer.write_gt(
                    {"T_camera_object": np.asarray(poses), "T_object_hand": stage.grasp.T_object_hand},
                    {
                        "object_name": shape.name,
                        "training_shape": asdict(shape),
                        "grasp": grasp,
                        "appearance": {**appearance.to_dict(), "background_built": stage.background},
                        "frame_lights": lights,
                        "object_look": {"rgba": list(look.rgba), "texture": pattern},
                        "mask_values": {"background": 0, "hand": 1, "object": 2},
                        "note": "training data: a training shape, never an evaluation object",
                    },
                )
                writer.commit(
                    {
                        "object_name": shape.name,
                        "object_source": "training",
                        "grasp": grasp,
                        "seed": job["seed"],
                        "software": f"demograsp {demograsp.__version__}",
                        "notes": f"training sample {job['subset']}/{job['index']}: free poses, one grasp",
                    }
                )
        except (UnreachableError, FormatError) as exc:  # FormatError: random_urdf_168, an OBJ of NaN vertices
            failures.append({"shape": shape.name, "grasp": grasp, "why": str(exc)[:120]})
            continue
        return {
            "folder": str(folder.relative_to(job["out"])),
            "subset": job["subset"],
            "shape": shape.name,
            "grasp": grasp,
            "frames": job["frames"],
            "failures": failures,
            "seconds": round(time.perf_counter() - started, 3),
        }
    return {"folder": None, "subset": job["subset"], "shape": None, "failures": failures}


def _shapes_from(split_path: Path | None, sim) -> tuple[dict, list, str]:
    """The split's shapes (verified against their hashes) and a description of where they came from."""
    import hashlib

    from sim.world.training_objects import read_split, training_shapes, training_split

    cfg = sim.demonstrator.training
    if split_path is None:
        shapes = training_shapes(cfg.primitives_per_kind, cfg.size_range_m)
        document, _ = training_split(shapes, _default_object_dirs([]), cfg.validation_share)
        return document, [s for s in shapes if s.name in {e["name"] for e in document["shapes"]}], "registry"
    if not split_path.is_file():
        from demograsp.errors import InputError

        raise InputError(f"--split {split_path}: no such file")
    document, shapes = read_split(split_path)
    return document, shapes, f"{split_path} (sha256 {hashlib.sha256(split_path.read_bytes()).hexdigest()})"


def _default_object_dirs(dirs: list[Path]) -> list[Path]:
    """Evaluation object folders: those given plus ../shared/objects/ycb when present."""
    from demograsp.paths import ycb_dir

    found = ycb_dir()
    out = list(dirs)
    if found is not None and all(Path(d).resolve() != found.resolve() for d in out):
        out.append(found)
    return out


def _refuse_evaluation_meshes(document: dict, object_dirs: list[Path]) -> None:
    from demograsp.errors import InputError
    from sim.world.training_objects import evaluation_meshes, mesh_sha256

    banned = {
        mesh_sha256(p.read_bytes()): name for name, paths in evaluation_meshes(object_dirs).items() for p in paths
    }
    for entry in document["shapes"]:
        if entry["sha256"] in banned:
            raise InputError(
                f"the split lists {entry['name']} whose mesh is evaluation object {banned[entry['sha256']]}'s; "
                "training data is never made from evaluation objects"
            )


def make_training_data(
    out: Path,
    count: int,
    val_count: int,
    seed: int = 0,
    split_path: Path | None = None,
    object_dirs: list[Path] = (),
    workers: int = 1,
    image_scale: float = 1.0,
    depth_noise: bool = True,
    task: str = "segmentation",
    progress=None,
    sim=None,
) -> dict:
    """Render ``count`` training and ``val_count`` validation frames into ``out``; returns the manifest.

    Raises:
        InputError: bad counts or task, an occupied ``out``, or a split that lists an evaluation mesh.
        FormatError: the split file is unreadable or a mesh changed since it was written.
    """
    import shutil
    import time
    from concurrent.futures import ProcessPoolExecutor
    from dataclasses import asdict

    import numpy as np

    import demograsp
    from demograsp.camera import HSR_HEAD_INTRINSICS
    from demograsp.errors import InputError
    from demograsp.progress import NullProgress
    from sim.config import SimConfig

    sim = sim if sim is not None else SimConfig()
    cfg = sim.demonstrator.training
    if task not in TASKS:
        raise InputError(f"--task {task!r}: choose one of {', '.join(TASKS)}")
    if count < 1 or val_count < 0:
        raise InputError(f"--count {count} / --val-count {val_count}: need at least one training frame")
    if not 1 <= workers <= 64:
        raise InputError(f"--workers {workers}: must be 1-64")
    sim.camera.check_image_scale(image_scale)
    intrinsics = HSR_HEAD_INTRINSICS.scaled(image_scale) if image_scale != 1.0 else HSR_HEAD_INTRINSICS
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"--out {out}: exists and is not an empty folder; choose another path")
    document, shapes, source = _shapes_from(split_path, sim)
    object_dirs = _default_object_dirs(list(object_dirs))
    _refuse_evaluation_meshes(document, object_dirs)
    subset_of = {e["name"]: e["subset"] for e in document["shapes"]}
    partial = out.with_name(out.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    progress = progress if progress is not None else NullProgress()
    jobs = []
    for subset, frames_wanted in (("train", count), ("val", val_count)):
        pool = [s for s in shapes if subset_of[s.name] == subset]
        if frames_wanted and not pool:
            raise InputError(f"the split has no {subset} shapes")
        order = np.random.default_rng([seed, _SUBSETS[subset]]).permutation(len(pool)) if pool else []
        pool = [pool[i] for i in order]
        sessions = math.ceil(frames_wanted / cfg.frames_per_shape)
        for i in range(sessions):
            jobs.append(
                {
                    "out": str(partial),
                    "subset": subset,
                    "index": i,
                    "seed": seed,
                    # the shape of this sample, then those tried if it cannot be held
                    "shapes": [asdict(pool[(i + a * 7919) % len(pool)]) for a in range(cfg.attempts)],
                    "frames": min(cfg.frames_per_shape, frames_wanted - i * cfg.frames_per_shape),
                    "image_scale": image_scale,
                    "depth_noise": depth_noise,
                    "sim": sim.model_dump(mode="json"),
                }
            )
    started = time.perf_counter()
    results = []
    try:
        if workers == 1:
            for job in jobs:
                results.append(_session(job))
                progress.update(1)
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool_exec:
                for result in pool_exec.map(_session, jobs):
                    results.append(result)
                    progress.update(1)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    finally:
        progress.close()
    samples = [r for r in results if r["folder"] is not None]
    manifest = {
        "format": DATA_FORMAT,
        "format_version": DATA_VERSION,
        "task": task,
        "seed": seed,
        "split": source,
        "evaluation_objects_excluded": document["evaluation_objects"],
        "frames": {subset: sum(r["frames"] for r in samples if r["subset"] == subset) for subset in ("train", "val")},
        "image_size": [intrinsics.width, intrinsics.height],
        "depth_noise": depth_noise,
        "samples": [{k: r[k] for k in ("folder", "subset", "shape", "grasp", "frames", "seconds")} for r in samples],
        "failed_samples": [r for r in results if r["folder"] is None],
        "grasp_failures": [f for r in results for f in r["failures"]],
        "workers": workers,
        "seconds": round(time.perf_counter() - started, 1),
        "software": f"demograsp {demograsp.__version__}",
        "config": {
            "training": cfg.model_dump(mode="json"),
            "appearance": sim.demonstrator.appearance.model_dump(mode="json"),
        },
    }
    (partial / "manifest.json").write_text(json.dumps(manifest, indent=1))
    if out.exists():
        out.rmdir()
    partial.rename(out)
    return manifest


def _run_make(args: argparse.Namespace) -> int:
    from demograsp.progress import progress_bar
    from sim.config import SimConfig

    cfg = SimConfig().demonstrator.training
    val = args.val_count if args.val_count is not None else max(1, args.count // 10)
    sessions = math.ceil(args.count / cfg.frames_per_shape) + math.ceil(val / cfg.frames_per_shape)
    bar = progress_bar(sessions, "make-training-data", unit="grasp", enabled=not (args.json or args.quiet))
    manifest = make_training_data(
        args.out,
        args.count,
        val,
        seed=args.seed,
        split_path=args.split,
        object_dirs=list(args.object_dir),
        workers=args.workers,
        image_scale=args.image_scale,
        depth_noise=not args.no_noise,
        task=args.task,
        progress=bar,
    )
    summary = {k: manifest[k] for k in ("task", "seed", "split", "frames", "seconds", "workers")}
    summary["samples"], summary["grasp_failures"] = len(manifest["samples"]), len(manifest["grasp_failures"])
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"make-training-data: {manifest['frames']['train']} training and {manifest['frames']['val']} validation "
            f"frames from {summary['samples']} held shapes in {manifest['seconds']:.0f} s "
            f"({summary['grasp_failures']} grasps that did not hold were redrawn) -> {args.out}"
        )
    return 0


def add_training_data_command(sub: argparse._SubParsersAction) -> None:
    """Add ``make-training-data`` to the ``demograsp sim`` command group."""
    p = sub.add_parser(
        "make-training-data",
        help="render training images of training shapes held by varied hands (never evaluation objects)",
        description="Hands of drawn size, skin, sleeve, light and background hold the training shapes of a "
        "split (random URDFs of pybullet_data and generated primitives, never an evaluation object) in "
        "posed grasps; each grasp is rendered in a few free poses. Writes demonstration folders with "
        "ground-truth masks under DIR/train and DIR/val, and DIR/manifest.json.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder to write (must not exist)")
    p.add_argument("--task", default="segmentation", help=f"what the data is for ({', '.join(TASKS)})")
    p.add_argument("--count", type=int, default=3000, help="training frames (default: %(default)s)")
    p.add_argument("--val-count", type=int, default=None, help="validation frames (default: count / 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of everything drawn (default: %(default)s)")
    p.add_argument("--split", type=Path, help="split file (default: the training-shape registry, as generated)")
    p.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="evaluation objects to keep out, besides the built-ins and ../shared/objects/ycb (repeatable)",
    )
    p.add_argument("--workers", type=int, default=1, help="processes rendering in parallel (default: %(default)s)")
    p.add_argument("--image-scale", type=float, default=1.0, help="fraction of 640x480 (default: %(default)s)")
    p.add_argument("--no-noise", action="store_true", help="exact depth (no sensor noise model)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run_make)


def _split_text(document: dict) -> str:
    """The split as JSON with one shape per line (reviewable diffs, a few hundred KB)."""
    head = {k: v for k, v in document.items() if k != "shapes"}
    text = json.dumps(head, indent=1)[:-2]
    rows = ",\n  ".join(json.dumps(e, separators=(", ", ": ")) for e in document["shapes"])
    return f'{text},\n "shapes": [\n  {rows}\n ]\n}}\n'


def _run_split(args: argparse.Namespace) -> int:
    from sim.config import SimConfig
    from sim.world.training_objects import training_shapes, training_split

    cfg = SimConfig().demonstrator.training
    shapes = training_shapes(cfg.primitives_per_kind, cfg.size_range_m, seed=args.seed)
    document, dropped = training_split(
        shapes, _default_object_dirs(list(args.object_dir)), cfg.validation_share, seed=args.seed
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(_split_text(document))
    counts = {s: sum(e["subset"] == s for e in document["shapes"]) for s in ("train", "val")}
    print(
        f"training-split: {counts['train']} training and {counts['val']} validation shapes, "
        f"{len(document['evaluation_objects'])} evaluation objects excluded"
        + (f", {len(dropped)} shapes dropped for sharing an evaluation mesh" if dropped else "")
        + f" -> {args.out}"
    )
    return 0


def add_training_split_command(sub: argparse._SubParsersAction) -> None:
    """Add ``training-split`` to the ``demograsp sim`` command group."""
    p = sub.add_parser(
        "training-split",
        help="write the split file: every training shape with its mesh sha256, train / val, evaluation objects",
        description="List the training shapes (random URDFs of pybullet_data and generated primitives) with "
        "the sha256 of their mesh content and a held-out validation subset, and name the evaluation "
        "objects (built-ins, ../shared/objects/ycb, --object-dir) that are never among them.",
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="split file to write (JSON)")
    p.add_argument(
        "--object-dir", type=Path, action="append", default=[], metavar="DIR", help="more evaluation objects"
    )
    p.add_argument("--seed", type=int, default=0, help="shape sizes, orientations and validation draw")
    p.set_defaults(func=_run_split)
