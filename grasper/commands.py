"""Handlers of ``demograsp grasper serve`` and ``query`` (heavy imports happen here)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from demograsp.errors import FormatError, InputError, NotFoundError

__all__ = ["run_serve", "run_query", "result_table", "result_json"]


def _config(args: argparse.Namespace):
    from demograsp.config import load_config
    from grasper.config import GrasperConfig

    return load_config(GrasperConfig, "grasper", args.config)


def _open_library(path: Path):
    from library.store import Library

    if not Path(path).is_dir():
        raise NotFoundError(f"--library {path}: no such folder")
    return Library(Path(path), create=False, threadsafe=True)


def _local_planner(path: Path, config):
    from grasper.planner import GraspPlanner

    library = _open_library(path)
    try:
        return GraspPlanner(library.checkout(library.head_number()), config)
    finally:
        library.close()


def run_serve(args: argparse.Namespace) -> int:
    import logging

    from demograsp.paths import user_data_dir
    from demograsp.transport import zenoh_config_from_args
    from grasper.feeds import FolderFeed, RemoteFeed
    from grasper.service import ServeConfig, serve

    if args.frames < 0 or args.duration < 0:
        raise InputError("--frames and --duration must be >= 0")
    config = _config(args)
    zconf = zenoh_config_from_args(args)
    s = config.service
    if args.library is not None:
        planner = _local_planner(args.library, config)
        feed = FolderFeed(args.library, s.library_poll_s)
    else:
        planner = None  # the first version comes over zenoh
        cache = args.cache or user_data_dir() / "grasper-cache"
        feed = RemoteFeed(cache, args.namespace, s.library_timeout_s, s.library_resync_s)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    serve_config = ServeConfig(config, feed, namespace=args.namespace, max_frames=args.frames, duration_s=args.duration)
    stats = serve(planner, serve_config, zconf, on_ready=lambda: print("grasper: ready", flush=True))
    if args.json:
        print(json.dumps(stats))
    else:
        print(
            f"grasper: {stats['planned']} frames planned, {stats['queries']} queries, {stats['dropped']} frames "
            f"dropped for newer ones, {stats['rejected']} rejected, {stats['reloads']} library reloads"
        )
    return 0


def _read_frame(path: Path):
    from demograsp.protocol import SceneFrame

    if not path.is_file():
        raise NotFoundError(f"--frame {path}: no such file")
    try:
        return SceneFrame.from_bytes(path.read_bytes())
    except FormatError as exc:
        raise FormatError(f"--frame {path}: not a scene_frame message ({exc})") from None


def _next_frame(session, camera: str, namespace: str, timeout_s: float):
    import threading

    from demograsp import keys
    from demograsp.protocol import SceneFrame

    got, box = threading.Event(), []

    def on_sample(sample):
        if not got.is_set():
            box.append(sample.payload.to_bytes())
            got.set()

    key = keys.camera_rgbd(camera, namespace)
    subscriber = session.declare_subscriber(key, on_sample)
    try:
        if not got.wait(timeout_s):
            raise NotFoundError(
                f"--camera {camera}: no frame on {key} within {timeout_s:g} s (is a camera publishing?)"
            )
    finally:
        subscriber.undeclare()
    return SceneFrame.from_bytes(box[0])


def _ask(session, frame_bytes: bytes, target: str | None, namespace: str, timeout_s: float):
    from demograsp import keys
    from demograsp.protocol import ErrorReport, GraspResult
    from grasper.service import TARGET_PARAMETER

    selector = keys.grasp_query(namespace)
    if target:
        selector += f"?{TARGET_PARAMETER}={target}"
    replies = list(session.get(selector, payload=frame_bytes, timeout=timeout_s))
    for reply in replies:
        if reply.ok is not None:
            return GraspResult.from_bytes(reply.ok.payload.to_bytes())
    for reply in replies:
        report = ErrorReport.from_bytes(reply.err.payload.to_bytes())
        error = {"input": InputError, "not_found": NotFoundError, "format": FormatError}.get(report.kind)
        if error is None:
            from library.remote import ServiceError

            raise ServiceError(f"grasper service failed ({report.kind}): {report.why}")
        raise error(f"grasper service refused the request: {report.why}")
    raise NotFoundError(
        f"no grasper answered {selector} within {timeout_s:g} s: is `demograsp grasper serve` running "
        "with the same --namespace and transport flags?"
    )


def run_query(args: argparse.Namespace) -> int:
    from demograsp.keys import validate_namespace
    from demograsp.transport import open_session, zenoh_config_from_args

    if not args.timeout > 0:
        raise InputError(f"--timeout {args.timeout}: must be > 0 seconds")
    if args.target is not None:
        validate_namespace(args.target)  # names are key tokens too: letters, digits, _ and -
    config = _config(args)
    if args.library is not None and not Path(args.library).is_dir():
        raise NotFoundError(f"--library {args.library}: no such folder")
    frame = _read_frame(args.frame) if args.frame is not None else None
    planner = _local_planner(args.library, config) if args.library is not None else None
    needs_session = frame is None or planner is None
    session = open_session(zenoh_config_from_args(args)) if needs_session else None
    try:
        if frame is None:
            frame = _next_frame(session, validate_namespace(args.camera), args.namespace, args.timeout)
        if planner is not None:
            result = planner.plan(frame, args.target)
        else:
            result = _ask(session, frame.to_bytes(), args.target, args.namespace, args.timeout)
    finally:
        if session is not None:
            session.close()
    print(json.dumps(result_json(result), indent=1) if args.json else result_table(result))
    return 0


def result_json(result) -> dict:
    """A grasp_result as JSON: the message's fields (poses row-major, 16 numbers)."""
    return {
        "frame_id": result.frame_id,
        "camera_id": result.camera_id,
        "library_version": result.library_version,
        "processing_time_s": result.processing_time_s,
        "objects": [o.to_json() for o in result.objects],
    }


def result_table(result) -> str:
    """A grasp_result as aligned lines: one per (object, grasp), best first."""
    names = list(dict.fromkeys(o.name for o in result.objects))
    lines = [
        f"frame {result.frame_id} (camera {result.camera_id or '-'}), library version {result.library_version}, "
        f"{result.processing_time_s:.3f} s: {len(names)} object(s), {len(result.objects)} grasp(s)"
    ]
    if not result.objects:
        lines.append("no library object found")
        return "\n".join(lines)
    lines.append(
        f"{'#':>2}  {'object':<20} {'score':>5}  {'object x y z (m)':<20} {'yaw':>6}  {'grasp':<8} "
        f"{'open mm':>7}  {'palm x y z (m)':<20} approach"
    )
    for i, o in enumerate(result.objects, 1):
        T, P = np.asarray(o.T_base_object), np.asarray(o.T_base_palm)
        yaw = math.degrees(math.atan2(T[1, 0], T[0, 0]))
        lines.append(
            f"{i:>2}  {o.name:<20} {o.score:5.2f}  {_xyz(T):<20} {yaw:6.1f}  {o.grasp_source:<8} "
            f"{1000 * o.opening_m:7.1f}  {_xyz(P):<20} {_xyz(P[:3, 2], 2)}"
        )
    return "\n".join(lines)


def _xyz(T, digits: int = 3) -> str:
    v = np.asarray(T)
    v = v[:3, 3] if v.ndim == 2 else v
    return " ".join(f"{x:.{digits}f}" for x in v)
