"""``demograsp sim evaluate``: grasp trials after the paper's protocol, with a summary table."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from demograsp.cligroup import add_config_flag, add_json_flag

__all__ = ["add_evaluate_command", "machine_info"]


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

    for d in args.object_dir:
        if not d.is_dir():
            raise InputError(f"--object-dir {d}: no such folder")
    return list(args.object_dir)


def _run(args: argparse.Namespace) -> int:
    from demograsp.config import load_config
    from demograsp.errors import InputError
    from demograsp.progress import progress_bar
    from sim.config import SimConfig
    from sim.evaluation.harness import format_table, run_trials, summarize
    from sim.evaluation.sources import GRASP_SOURCES

    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    if not names:
        raise InputError("--objects: give at least one object name")
    if not 1 <= args.trials <= 1000:
        raise InputError(f"--trials {args.trials}: must be 1 to 1000 per object")
    if args.source not in GRASP_SOURCES:
        raise InputError(f"--source {args.source!r}: choose one of {sorted(GRASP_SOURCES)}")
    dirs = _object_dirs(args)
    sim_config = load_config(SimConfig, "sim", args.config)
    bar = progress_bar(len(names) * args.trials, "trials", unit="trial", enabled=not args.json)
    with bar:
        results = run_trials(
            names,
            args.trials,
            args.seed,
            dirs,
            others=args.others,
            source=args.source,
            progress=bar,
            sim_config=sim_config,
        )
    rows = summarize(results)
    report = {
        "benchmark": "grasp trials",
        "source": args.source,
        "trials_per_object": args.trials,
        "seed0": args.seed,
        "others_per_scene": args.others,
        "object_dirs": [str(d) for d in dirs],
        "summary": rows,
        "trials": [r.to_dict() for r in results],
        "machine": machine_info(),
    }
    if args.report:
        from sim.evaluation.report import evaluation_html

        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(json.dumps(report, indent=2))
        args.report.with_suffix(".html").write_text(evaluation_html(report))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        where = (
            f"{args.others} other objects per scene, spread over the front half"
            if args.others
            else "table areas cycled 0,1,2"
        )
        print(
            f"grasp trials: source {args.source}, {args.trials} per object, "
            f"seeds {args.seed}..{args.seed + args.trials - 1}, {where}"
        )
        print(format_table(rows))
        if args.report:
            print(f"wrote {args.report} and {args.report.with_suffix('.html')}", file=sys.stderr)
    return 0


def add_evaluate_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="run seeded grasp trials (paper protocol) and print success rates",
        description="Per object: N trials, trial i with seed SEED+i, table areas cycled; success is "
        "decided by the physics (lifted and held 3 s). The 'oracle' source grasps from the "
        "true object pose: it measures the robot and physics (the ceiling), not perception.",
    )
    p.add_argument("--objects", default="mug,duck,block,lego", help="comma-separated names (default: %(default)s)")
    p.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder of <Name>/model.urdf objects, e.g. ../shared/objects/ycb (repeatable)",
    )
    p.add_argument("--trials", type=int, default=15, help="trials per object (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default: %(default)s)")
    p.add_argument(
        "--others",
        type=int,
        default=0,
        help="multi-object scenes: this many other objects on the table besides the target",
    )
    p.add_argument("--source", default="oracle", help="where grasp candidates come from (this build: oracle)")
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="JSON",
        help="also write the full report here (JSON) and beside it as HTML",
    )
    add_config_flag(p)
    add_json_flag(p)
    p.set_defaults(func=_run)
