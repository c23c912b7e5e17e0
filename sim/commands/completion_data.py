"""``demograsp sim make-completion-data``: shape completion's training data (:mod:`sim.world.completion_samples`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_completion_data_command"]


def _run(args: argparse.Namespace) -> int:
    from demograsp.progress import progress_bar
    from sim.world.completion_samples import make_completion_data

    with progress_bar(args.count + args.val_count, "completion data", unit="sample", enabled=not args.quiet) as bar:
        manifest = make_completion_data(
            args.out, args.count, args.val_count, args.seed, args.split, args.workers, progress=bar
        )
    if args.json:
        print(json.dumps(manifest, indent=1))
    else:
        for subset, figures in manifest["subsets"].items():
            print(f"{subset}: {figures}")
        print(f"wrote {args.out} in {manifest['seconds']} s")
    return 0


def add_completion_data_command(sub: argparse._SubParsersAction) -> None:
    from demograsp.cligroup import add_json_flag

    p = sub.add_parser(
        "make-completion-data",
        help="partial object volumes of training shapes and their true occupancy (shape completion's data)",
        description="Cast short demonstrations of the split's training shapes (never an evaluation object) "
        "held by a hand, turned through a drawn share of a full turn, and write each sample's observation "
        "grid and true occupancy (format demograsp-completion-data).",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="output folder (new, or earlier completion data: replaced)",
    )
    p.add_argument("--count", type=int, default=3000, help="training samples (default: %(default)s)")
    p.add_argument("--val-count", type=int, default=200, help="validation samples (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    p.add_argument("--split", type=Path, help="split file (default: teacher/data/split.json)")
    p.add_argument("--workers", type=int, default=2, help="processes (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_json_flag(p)
    p.set_defaults(func=_run)
