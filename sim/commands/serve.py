"""``demograsp sim serve``: run the simulated HSR world as a zenoh service."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demograsp.transport import add_transport_args

__all__ = ["add_serve_command", "add_world_args", "world_config_from_args"]


def add_world_args(parser: argparse.ArgumentParser) -> None:
    """Flags describing a :class:`sim.world.world.WorldConfig`."""
    parser.add_argument("--objects", default="mug", help="comma-separated object names (default: %(default)s)")
    parser.add_argument("--object-dir", type=Path, action="append", default=[], metavar="DIR",
                        help="folder of <Name>/model.urdf objects, e.g. ../shared/objects/ycb (repeatable)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default: %(default)s)")
    parser.add_argument("--area", type=int, choices=(0, 1, 2), default=None,
                        help="table area for single-object scenes (default: cycle)")
    parser.add_argument("--no-noise", action="store_true", help="exact depth (no sensor noise model)")
    parser.add_argument("--camera-id", default="head", help="camera id in the zenoh keys (default: %(default)s)")
    parser.add_argument("--image-scale", type=float, default=1.0,
                        help="render at this fraction of 640x480 (default: %(default)s)")


def world_config_from_args(args: argparse.Namespace):
    from demograsp.errors import InputError
    from demograsp.keys import validate_namespace
    from sim.world.world import WorldConfig

    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    if not 1 <= len(names) <= 6:
        raise InputError(f"--objects {args.objects!r}: give 1 to 6 comma-separated object names")
    if not 0.05 <= args.image_scale <= 2.0:
        raise InputError(f"--image-scale {args.image_scale}: must be between 0.05 and 2.0")
    for d in args.object_dir:
        if not d.is_dir():
            raise InputError(f"--object-dir {d}: no such folder")
    validate_namespace(args.camera_id)
    return WorldConfig(objects=names, object_dirs=list(args.object_dir), seed=args.seed, area=args.area,
                       depth_noise=not args.no_noise, camera_id=args.camera_id, image_scale=args.image_scale)


def _run(args: argparse.Namespace) -> int:
    import logging

    from demograsp.errors import InputError
    from demograsp.transport import zenoh_config_from_args
    from sim.service import ServeConfig, serve
    from sim.world.world import SimWorld

    if args.rate <= 0 or args.rate > 30:
        raise InputError(f"--rate {args.rate}: must be in (0, 30] frames per second")
    if args.frames < 0 or args.duration < 0:
        raise InputError("--frames and --duration must be >= 0")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    zconf = zenoh_config_from_args(args)
    world = SimWorld.create(world_config_from_args(args))
    config = ServeConfig(rate_hz=args.rate, max_frames=args.frames, duration_s=args.duration,
                         reset_after_grasp=not args.keep_scene, namespace=args.namespace)
    try:
        stats = serve(world, config, zconf, on_ready=lambda: print("sim: ready", flush=True))
    finally:
        world.close()
    print(json.dumps(stats) if args.json else
          f"sim: {stats['frames']} frames published, {stats['commands']} grasps executed "
          f"({stats['successes']} succeeded), {stats['rejected']} commands rejected")
    return 0


def add_serve_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="publish head-camera frames and execute grasp commands over zenoh",
                       description="Run the PyBullet HSR world as a service: frames on "
                                   "demograsp/<ns>/camera/<id>/rgbd, grasp commands on demograsp/<ns>/sim/execute.")
    add_world_args(p)
    p.add_argument("--rate", type=float, default=2.0, help="frames per second (default: %(default)s)")
    p.add_argument("--frames", type=int, default=0, help="stop after N frames (0: never)")
    p.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: never)")
    p.add_argument("--keep-scene", action="store_true", help="do not rebuild the scene after each grasp")
    p.add_argument("--json", action="store_true", help="print the final counters as JSON")
    add_transport_args(p)
    p.set_defaults(func=_run)
