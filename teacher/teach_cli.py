"""``demograsp teach DEMO_DIR``: the handler (heavy imports live here, not in teacher/cli.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["run_teach", "summary_table"]


def _name(args: argparse.Namespace) -> str:
    """The object name: --name, else meta.json's object_name; checked before any work."""
    from demograsp.errors import InputError
    from library.format import validate_name

    name = args.name
    if name is None:
        meta = Path(args.demo_dir) / "meta.json"
        try:
            name = json.loads(meta.read_text()).get("object_name") if meta.is_file() else None
        except (OSError, ValueError):
            name = None
        if not name:
            raise InputError("--name: give the object's name (the demonstration's meta.json names none)")
    try:
        return validate_name(name)
    except InputError as exc:
        raise InputError(f"--name {name!r}: {exc}") from None


def summary_table(summary: dict) -> str:
    """The summary as aligned lines."""
    t = summary["timings_s"]
    stages = "  ".join(f"{k} {v:.1f}s" for k, v in t.items())

    def mm(x):
        return "-" if x is None else f"{1000 * x:.2f} mm"

    def _completion_text(c: dict) -> str:
        if not c.get("ran"):
            return "not run (--no-completion)"
        return f"ran: confidence {c['confidence']:.2f}, {c['added_points']} points added"

    rows = [
        ("object", summary["name"]),
        ("frames used", f"{summary['frames_used']} of {summary['frames_total']}"),
        ("masks", summary["mask_source"]),
        ("time per stage", stages),
        ("total", f"{sum(t.values()):.1f} s"),
        ("tracking residual", mm(summary["tracking_residual_m"])),
        ("hand-fit residual", mm(summary["hand_fit_residual_m"])),
        (
            "segmentation confidence",
            "-" if summary["segmentation_confidence"] is None else f"{summary['segmentation_confidence']:.3f}",
        ),
        ("grasp kind", summary["grasp_kind"]),
        ("opening", f"{summary['opening_m'] * 1000:.1f} mm"),
        ("completion", _completion_text(summary["completion"])),
        ("new version", str(summary["version"])),
        ("record id", (summary["record_id"] or "-")[:16]),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _remote(args: argparse.Namespace, name: str) -> int:
    from demograsp.errors import InputError
    from demograsp.transport import open_session, zenoh_config_from_args
    from teacher.remote import upload_and_teach

    if args.library is not None or args.debug_dir is not None:
        raise InputError("--remote teaches on the teacher's machine: --library and --debug-dir do not apply")
    with open_session(zenoh_config_from_args(args)) as session:
        summary = upload_and_teach(
            args.demo_dir,
            name,
            session,
            args.namespace,
            masks=args.masks,
            completion=not args.no_completion,
            show=not (args.quiet or args.json),
        )
    print(json.dumps(summary, indent=2) if args.json else summary_table(summary))
    return 0


def run_serve(args: argparse.Namespace) -> int:
    """``demograsp teacher serve``."""
    import logging
    import signal
    import threading

    from demograsp.config import load_config
    from demograsp.errors import InputError
    from demograsp.paths import user_data_dir
    from demograsp.transport import zenoh_config_from_args
    from teacher.config import TeacherConfig
    from teacher.service import TeachServeConfig, serve
    from teacher.store import LocalStore, RemoteStore

    if args.upload_timeout <= 0 or not 0 <= args.max_queued <= 16:
        raise InputError("--upload-timeout must be > 0 and --max-queued 0 to 16")
    if not 4096 <= args.chunk_bytes <= 48 * 1024 * 1024:
        raise InputError("--chunk-bytes must be 4096 to 48 MiB (a chunk travels in one 64 MiB message)")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    teacher_config = load_config(TeacherConfig, "teacher", args.config)
    zconf = zenoh_config_from_args(args)
    if args.library is not None:
        store = LocalStore(args.library)
    else:
        cache = args.cache or user_data_dir() / "teacher_cache"

        def store(session):
            return RemoteStore(session, cache, args.namespace)

    config = TeachServeConfig(
        chunk_bytes=args.chunk_bytes,
        namespace=args.namespace,
        upload_timeout_s=args.upload_timeout,
        max_queued=args.max_queued,
        work_dir=args.work_dir or user_data_dir() / "teacher_uploads",
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    stats = serve(
        store,
        config,
        zconf,
        stop=stop,
        on_ready=lambda: print("teacher: ready", flush=True),
        teacher_config=teacher_config,
    )
    print(json.dumps(stats))
    return 0


def run_teach(args: argparse.Namespace) -> int:
    from demograsp.config import load_config
    from library.format import default_library_dir
    from teacher.config import TeacherConfig
    from teacher.pipeline import teach

    name = _name(args)
    if args.remote:
        return _remote(args, name)
    config = load_config(TeacherConfig, "teacher", args.config)
    library = args.library or default_library_dir()
    result = teach(
        args.demo_dir,
        name,
        library,
        use_masks=args.masks,
        completion=not args.no_completion,
        config=config,
        show_progress=not (args.quiet or args.json),
    )
    if args.debug_dir is not None:
        from teacher.debug import write_debug

        page = write_debug(result, args.debug_dir)
        if not args.json:
            print(f"debug page: {page}", file=sys.stderr)
    summary = result.summary()
    if args.json:
        print(json.dumps({**summary, "library": str(library)}, indent=2))
    else:
        for warning in result.warnings:
            print(f"teach: warning: {warning}", file=sys.stderr)
        print(summary_table(summary))
    return 0
