"""``demograsp sim serve``: run the simulated HSR world as a zenoh service."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demograsp.cligroup import add_config_flag
from demograsp.transport import add_transport_args

__all__ = ["add_serve_command", "add_world_args", "world_config_from_args"]


def add_world_args(parser: argparse.ArgumentParser) -> None:
    """Flags describing a :class:`sim.world.world.WorldConfig`."""
    parser.add_argument("--objects", default="mug", help="comma-separated object names (default: %(default)s)")
    parser.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder of <Name>/model.urdf objects, e.g. ../shared/objects/ycb (repeatable)",
    )
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default: %(default)s)")
    parser.add_argument(
        "--area", type=int, choices=(0, 1, 2), default=None, help="table area for single-object scenes (default: cycle)"
    )
    parser.add_argument("--no-noise", action="store_true", help="exact depth (no sensor noise model)")
    parser.add_argument("--camera-id", default="head", help="camera id in the zenoh keys (default: %(default)s)")
    parser.add_argument(
        "--image-scale", type=float, default=1.0, help="render at this fraction of 640x480 (default: %(default)s)"
    )


def world_config_from_args(args: argparse.Namespace, sim):
    """The :class:`~sim.world.world.WorldConfig` of the flags (``sim``: the typed SimConfig)."""
    from demograsp.errors import InputError
    from demograsp.keys import validate_namespace
    from sim.world.world import WorldConfig

    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    if not 1 <= len(names) <= sim.scene.max_objects:
        raise InputError(f"--objects {args.objects!r}: give 1 to {sim.scene.max_objects} comma-separated object names")
    sim.camera.check_image_scale(args.image_scale)
    for d in args.object_dir:
        if not d.is_dir():
            raise InputError(f"--object-dir {d}: no such folder")
    validate_namespace(args.camera_id)
    return WorldConfig(
        objects=names,
        object_dirs=list(args.object_dir),
        seed=args.seed,
        area=args.area,
        depth_noise=not args.no_noise,
        camera_id=args.camera_id,
        image_scale=args.image_scale,
    )


def _run(args: argparse.Namespace) -> int:
    import logging

    from demograsp.config import load_config
    from demograsp.errors import InputError
    from demograsp.transport import zenoh_config_from_args
    from sim.config import SimConfig
    from sim.service import ServeConfig, serve
    from sim.world.world import SimWorld

    top = SimConfig().service.max_rate_hz
    if args.rate is not None and not 0 < args.rate <= top:
        raise InputError(f"--rate {args.rate}: must be in (0, {top:g}] frames per second")
    service = {"rate_hz": args.rate} if args.rate is not None else {}
    if args.keep_scene:
        service["reset_after_grasp"] = False
    sim = load_config(SimConfig, "sim", args.config, {"service": service})
    if args.frames < 0 or args.duration < 0:
        raise InputError("--frames and --duration must be >= 0")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    zconf = zenoh_config_from_args(args)
    world = SimWorld.create(world_config_from_args(args, sim), sim)
    config = ServeConfig(sim.service, max_frames=args.frames, duration_s=args.duration, namespace=args.namespace)
    try:
        stats = serve(world, config, zconf, on_ready=lambda: print("sim: ready", flush=True))
    finally:
        world.close()
    print(
        json.dumps(stats)
        if args.json
        else f"sim: {stats['frames']} frames published, {stats['commands']} grasps executed "
        f"({stats['successes']} succeeded), {stats['rejected']} commands rejected"
    )
    return 0


def add_serve_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="publish head-camera frames and execute grasp commands over zenoh",
        description="Run the PyBullet HSR world as a service: frames on "
        "demograsp/<ns>/camera/<id>/rgbd, grasp commands on demograsp/<ns>/sim/execute.",
    )
    add_world_args(p)
    p.add_argument(
        "--rate", type=float, default=None, help="frames per second (default: the config's service.rate_hz, 2.0)"
    )
    p.add_argument("--frames", type=int, default=0, help="stop after N frames (0: never)")
    p.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: never)")
    p.add_argument("--keep-scene", action="store_true", help="do not rebuild the scene after each grasp")
    p.add_argument("--json", action="store_true", help="print the final counters as JSON")
    add_config_flag(p)
    add_transport_args(p)
    p.set_defaults(func=_run)
