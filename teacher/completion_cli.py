"""``demograsp teacher train-completion``: the command (the training is :mod:`teacher.completion_training`).

Without ``--data`` the data is made first by ``demograsp sim make-completion-data`` in a
subprocess (the teacher never imports the sim), or reused from the cache folder.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_train_completion_command"]


def _run(args: argparse.Namespace) -> int:
    import sys

    from demograsp.errors import InputError
    from teacher.completion_training import CompletionTrainingConfig, train_completion
    from teacher.training_cache import default_data_dir, make_data, training_config

    updates = {
        k: v
        for k, v in (("steps", args.steps), ("batch_size", args.batch_size), ("count", args.count))
        if v is not None
    }
    if args.val_count is not None:
        updates["val_count"] = args.val_count
    if args.count is not None and args.count < 1:
        raise InputError(f"--count {args.count}: need at least one training sample")
    config = training_config(CompletionTrainingConfig, updates)

    def log(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    data = args.data
    if data is None:
        data = default_data_dir("completion", args.seed, config.count, config.val_count)
        source = {
            "dir": str(data),
            "made_by": f"demograsp sim make-completion-data --count {config.count} --val-count {config.val_count} "
            f"--seed {args.seed} --split teacher/data/split.json",
        }
        if not (data / "manifest.json").is_file():
            make_data(["make-completion-data"], data, args.seed, config.count, config.val_count, args.workers, log)
        else:
            log(f"train-completion: reusing the training data in {data}")
    else:
        if not Path(data).is_dir():
            raise InputError(f"--data {data}: no such folder")
        source = {"dir": str(data), "made_by": "given with --data"}
    manifest = train_completion(
        Path(data), args.out, args.seed, config, log=log, data_source=source, show_progress=not args.json
    )
    summary = {
        "weights": str(Path(args.out) / manifest["weights"]),
        "weights_bytes": manifest["weights_bytes"],
        "validation": manifest["validation"],
        "timing": manifest["timing"],
    }
    print(json.dumps(summary, indent=2) if args.json else f"train-completion: wrote {summary['weights']}: {summary}")
    return 0


def add_train_completion_command(group: argparse._SubParsersAction) -> None:
    """Add ``train-completion`` to the ``demograsp teacher`` command group."""
    from demograsp.cligroup import add_json_flag

    default_out = Path(__file__).resolve().parent / "weights"
    p = group.add_parser(
        "train-completion",
        help="train the shape-completion 3D U-Net from partial volumes of training shapes (reproduces the "
        "shipped weights)",
        description="Train the 3D U-Net of shape completion from scratch with the class-averaged focal loss. "
        "Without --data, the data is made first by `demograsp sim make-completion-data` (a subprocess), "
        "from teacher/data/split.json (training shapes only).",
    )
    p.add_argument("--data", type=Path, metavar="DIR", help="training data folder (default: make it, or reuse it)")
    p.add_argument("--out", type=Path, default=default_out, metavar="DIR", help="where completion.pt/.json go")
    p.add_argument("--seed", type=int, default=0, help="seed of the data and of the training (default: 0)")
    p.add_argument("--steps", type=int, help="optimiser steps (default: the training config's)")
    p.add_argument("--batch-size", type=int, help="grids per step (default: the training config's)")
    p.add_argument("--count", type=int, help="training samples to make without --data (default: the config's)")
    p.add_argument("--val-count", type=int, help="validation samples to make without --data (default: the config's)")
    p.add_argument("--workers", type=int, default=2, help="processes making the data (default: %(default)s)")
    add_json_flag(p)
    p.set_defaults(func=_run)
