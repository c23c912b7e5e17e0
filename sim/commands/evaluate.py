"""``demograsp sim evaluate``: grasp trials after the paper's protocol, through the real processes.

``--method demograsp`` (the default) runs the system: a library service serves the records,
a grasper service answers each trial's head-camera frame over zenoh, and the sim executes
the returned grasps in order, judged by physics. ``--teach`` first records a demonstration
of every object and teaches it into a fresh library. ``baseline`` is the model-free
antipodal sampler on the same frames; ``oracle`` grasps from the true pose (the ceiling).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from demograsp.cligroup import add_config_flag, add_json_flag

__all__ = ["add_evaluate_command", "machine_info", "METHODS"]

METHODS = ("demograsp", "baseline", "oracle")


def machine_info() -> dict:
    import os
    import platform

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
    }


def _object_dirs(args) -> list[Path]:
    from demograsp.errors import InputError
    from demograsp.paths import ycb_dir

    for d in args.object_dir:
        if not d.is_dir():
            raise InputError(f"--object-dir {d}: no such folder")
    dirs = list(args.object_dir)
    if not dirs and ycb_dir() is not None:
        dirs = [ycb_dir()]
    return dirs


def _check(args, names) -> None:
    from demograsp.errors import InputError

    if not names:
        raise InputError("--objects: give at least one object name")
    if not 1 <= args.trials <= 1000:
        raise InputError(f"--trials {args.trials}: must be 1 to 1000 per object")
    if args.method == "demograsp" and args.library is None and not args.teach and not args.connect:
        raise InputError(
            "--method demograsp needs records: give --library LIB, or --teach to teach every object "
            "first, or --connect to a running grasper"
        )
    if args.teach and args.method != "demograsp":
        raise InputError("--teach makes a library for --method demograsp; the other methods need none")
    if not 0.0 < args.fraction <= 1.0:
        raise InputError(f"--fraction {args.fraction}: must be in (0, 1]")


def _run(args: argparse.Namespace) -> int:
    from demograsp.config import load_config
    from demograsp.progress import progress_bar
    from sim.config import SimConfig
    from sim.evaluation.harness import format_table, run_trials, summarize

    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    _check(args, names)
    dirs = _object_dirs(args)
    sim_config = load_config(SimConfig, "sim", args.config)
    out_dir = args.report.with_suffix("") if args.report else None
    teaching, services, options = None, None, {}
    try:
        if args.method == "demograsp":
            library = args.library
            if args.teach:
                from sim.evaluation.teaching import teach_objects

                library = library or (out_dir or Path("out/evaluate")) / "library"
                teaching = teach_objects(
                    names,
                    dirs,
                    library,
                    grasp=args.grasp,
                    fraction=args.fraction,
                    frames=args.demo_frames,
                    demo_seed=args.demo_seed,
                    completion=not args.no_completion,
                    work=(out_dir or Path("out/evaluate")),
                    show=not args.json,
                    config=args.config,
                )
            if args.connect:
                options = {"endpoint": args.connect, "namespace": args.namespace}
            else:
                from sim.evaluation.processes import start_services

                services = start_services(Path(library), args.namespace, config=args.config)
                options = {"endpoint": services.endpoint, "namespace": args.namespace}
        images = (out_dir / "grasps") if out_dir else None
        bar = progress_bar(len(names) * args.trials, f"trials ({args.method})", unit="trial", enabled=not args.json)
        with bar:
            results = run_trials(
                names,
                args.trials,
                args.seed,
                dirs,
                others=args.others,
                source=args.method,
                progress=bar,
                sim_config=sim_config,
                workers=args.workers,
                source_options=options,
                images_dir=images,
            )
    finally:
        if services is not None:
            services.stop()
    rows = summarize(results)
    report = {
        "benchmark": "grasp trials",
        "method": args.method,
        "source": args.method,
        "trials_per_object": args.trials,
        "seed0": args.seed,
        "others_per_scene": args.others,
        "object_dirs": [str(d) for d in dirs],
        "teaching": teaching,
        "summary": rows,
        "trials": [r.to_dict() for r in results],
        "machine": machine_info(),
    }
    if args.report:
        from sim.evaluation.report import evaluation_html

        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(json.dumps(report, indent=2, default=str))
        args.report.with_suffix(".html").write_text(evaluation_html(report, images))
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        where = (
            f"{args.others} other objects per scene, spread over the front half"
            if args.others
            else "table areas cycled"
        )
        print(
            f"grasp trials: method {args.method}, {args.trials} per object, "
            f"seeds {args.seed}..{args.seed + args.trials - 1}, {where}"
        )
        print(format_table(rows))
        if args.report:
            print(f"wrote {args.report} and {args.report.with_suffix('.html')}", file=sys.stderr)
    return 0


def add_evaluate_command(sub: argparse._SubParsersAction) -> None:
    from demograsp.grasp_kinds import GRASP_KINDS

    p = sub.add_parser(
        "evaluate",
        help="run seeded grasp trials (paper protocol) through the real processes and print success rates",
        description="Per object: N trials, trial i with seed SEED+i, table areas cycled; success is decided by the "
        "physics (lifted and held 3 s). --method demograsp (default) starts a library and a grasper service "
        "and asks the grasper for every trial's frame; baseline samples antipodal grasps on the frame; oracle "
        "grasps from the true pose (the ceiling, not perception).",
    )
    p.add_argument(
        "--method", choices=METHODS, default="demograsp", help="where grasps come from (default: %(default)s)"
    )
    p.add_argument("--objects", default="mug,duck,block,lego", help="comma-separated names (default: %(default)s)")
    p.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder of <Name>/model.urdf objects (default: ../shared/objects/ycb when present)",
    )
    p.add_argument("--trials", type=int, default=15, help="trials per object (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="first trial seed (default: %(default)s)")
    p.add_argument(
        "--others",
        type=int,
        default=0,
        help="multi-object scenes: this many other objects on the table besides the target",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="run the trials in N processes, each with its own simulator (same results as serial)",
    )
    p.add_argument("--library", type=Path, default=None, help="records to grasp with (--method demograsp)")
    p.add_argument(
        "--teach",
        action="store_true",
        help="first record a demonstration of every object and teach it into a fresh library",
    )
    p.add_argument("--grasp", choices=GRASP_KINDS, default="side", help="demonstrated grasp kind (--teach)")
    p.add_argument("--fraction", type=float, default=1.0, help="keep the first F of each demonstration (--teach)")
    p.add_argument("--demo-frames", type=int, default=300, help="frames of each demonstration (--teach)")
    p.add_argument(
        "--demo-seed",
        type=int,
        default=1000,
        help="seed of the first demonstration, separate from the trial seeds (--teach)",
    )
    p.add_argument("--no-completion", action="store_true", help="teach without shape completion (the ablation)")
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="JSON",
        help="also write the full report here (JSON), an HTML page beside it and grasp images",
    )
    p.add_argument(
        "--connect",
        default=None,
        metavar="ENDPOINT",
        help="join a running grasper (and library) at this zenoh endpoint instead of starting them",
    )
    p.add_argument("--namespace", default="default", help="zenoh key namespace (default: %(default)s)")
    add_config_flag(p)
    add_json_flag(p)
    p.set_defaults(func=_run)
