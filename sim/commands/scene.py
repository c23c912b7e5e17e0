"""``demograsp sim scene``: build a table scene and print where the objects settled."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from demograsp.cligroup import add_config_flag, add_json_flag

__all__ = ["add_scene_command", "gt_path", "CAMERA_EYE_WORLD"]

# a view from behind and above the robot's head, over the whole table
CAMERA_EYE_WORLD = (0.2, 0.0, 1.2)


def add_scene_command(sub: argparse._SubParsersAction) -> None:
    """Add ``scene`` to the ``demograsp sim`` subcommands."""
    parser = sub.add_parser(
        "scene",
        help="build a table scene (seeded) and print the settled object poses",
        description="Build the evaluation table scene with the given objects and print each object's settled "
        "pose in the world frame (x forward from the robot, z up; the table top is at z = 0.45 m).",
    )
    parser.add_argument("--objects", required=True, help="comma-separated object names (e.g. mug,duck)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default: %(default)s)")
    parser.add_argument(
        "--area",
        type=int,
        default=None,
        metavar="K",
        help="keep objects in table area 0, 1 or 2 (thirds of the front half along y); default: the whole front half",
    )
    parser.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder of <Name>/model.urdf objects (repeatable; default: built-ins plus "
        "../shared/objects/ycb when present)",
    )
    parser.add_argument("--settle-s", type=float, default=1.0, help="simulated settling time (default: %(default)s)")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="PNG",
        help="also render the scene from a camera above the robot and save it as PNG",
    )
    parser.add_argument(
        "--save-frame",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the HSR head-camera frame as the exact scene_frame message bytes (docs/protocol.md), "
        "and FILE.gt.json with T_base_camera and every object's T_base_object (row-major; for evaluation only)",
    )
    add_config_flag(parser)
    add_json_flag(parser)
    parser.set_defaults(func=_run)


def _object_dirs(args: argparse.Namespace) -> list[Path]:
    if args.object_dir:
        return list(args.object_dir)
    from demograsp.paths import ycb_dir

    ycb = ycb_dir()
    return [ycb] if ycb is not None else []


def _render_png(world, path: Path) -> None:
    from PIL import Image

    from demograsp.camera import HSR_HEAD_INTRINSICS, look_at
    from sim.world.render import render

    table = world.sim.table
    T_world_camera = look_at(CAMERA_EYE_WORLD, (*table.center_xy, table.top_z_m))
    frame = render(world.client, T_world_camera, HSR_HEAD_INTRINSICS)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame.rgb).save(path)


def gt_path(frame_path: Path) -> Path:
    """Where ``--save-frame FILE`` writes the ground truth: ``FILE.gt.json``."""
    return frame_path.with_name(frame_path.name + ".gt.json")


def _save_frame(world, path: Path) -> None:
    """The head-camera frame as scene_frame bytes, and its ground truth beside it (base frame, row-major)."""
    import numpy as np

    frame = world.capture()
    T_base_world = np.linalg.inv(world.T_world_base)
    gt = {
        "T_base_camera": np.asarray(frame.T_base_camera, dtype=float).reshape(-1).tolist(),
        "objects": [
            {"name": o.name, "T_base_object": (T_base_world @ world.scene.pose(o.name)).reshape(-1).tolist()}
            for o in world.scene.objects
        ],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(frame.to_bytes())
    gt_path(path).write_text(json.dumps(gt, indent=1))


def _run(args: argparse.Namespace) -> int:
    from demograsp.config import load_config
    from demograsp.errors import InputError
    from sim.config import SimConfig
    from sim.world.world import SimWorld, WorldConfig

    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    if not names:
        raise InputError(f"--objects {args.objects!r}: give 1 or more comma-separated object names")
    if args.out is not None and args.out.suffix.lower() != ".png":
        raise InputError(f"--out {args.out}: the image is written as PNG, give a path ending in .png")
    if not args.settle_s >= 0:
        raise InputError(f"--settle-s {args.settle_s}: must be >= 0 simulated seconds")
    sim = load_config(SimConfig, "sim", args.config, {"scene": {"settle_s": args.settle_s}})
    config = WorldConfig(objects=names, object_dirs=_object_dirs(args), seed=args.seed, area=args.area)
    with SimWorld(config, sim) as world:
        world.reset(seed=args.seed, area=args.area)
        rows = []
        for placed in world.scene.objects:
            T = placed.T_world_object
            rows.append(
                {
                    "name": placed.name,
                    "source": placed.spec.source,
                    "position_m": [round(float(v), 4) for v in T[:3, 3]],
                    "yaw_rad": round(math.atan2(T[1, 0], T[0, 0]), 4),
                    "T_world_object": [[round(float(v), 6) for v in row] for row in T],
                }
            )
        if args.out is not None:
            _render_png(world, args.out)
        if args.save_frame is not None:
            _save_frame(world, args.save_frame)
    if args.json:
        print(json.dumps({"seed": args.seed, "area": args.area, "objects": rows}, indent=2))
    else:
        area = "whole front half" if args.area is None else f"area {args.area}"
        print(f"scene seed {args.seed}, {area}:")
        print(f"{'name':<20} {'x_m':>7} {'y_m':>7} {'z_m':>7} {'yaw_deg':>8}")
        for row in rows:
            x, y, z = row["position_m"]
            print(f"{row['name']:<20} {x:7.3f} {y:7.3f} {z:7.3f} {math.degrees(row['yaw_rad']):8.1f}")
        if args.out is not None:
            print(f"rendered {args.out}")
        if args.save_frame is not None:
            print(f"wrote {args.save_frame} (scene_frame) and {gt_path(args.save_frame)}")
    return 0
