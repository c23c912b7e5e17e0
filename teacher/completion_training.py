"""``demograsp teacher train-completion``: train the shape-completion U-Net from scratch.

Data: ``demograsp sim make-completion-data`` (partial demonstrations of the split's
training shapes, ``teacher/data/split.json``; never an evaluation object), made in a
subprocess when ``--data`` is not given (the teacher never imports the sim). Training: the
class-averaged focal loss (:func:`teacher.completion.focal_loss`), AdamW with a cosine
schedule, every grid turned by a random one of the cube's 48 symmetries (input and target
together: a mirrored demonstration is a demonstration of the mirrored shape). Writes
``completion.pt`` and ``completion.json`` (the manifest: data, seed, settings, validation).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from pydantic import Field

from demograsp.config import Section

__all__ = ["CompletionTrainingConfig", "train_completion", "add_train_completion_command", "grid_iou"]


class CompletionTrainingConfig(Section):
    """Settings of the training (they go into the manifest).

    Attributes:
        steps: optimiser steps.
        batch_size: grids per step.
        learning_rate, weight_decay: AdamW's.
        gamma: the focal loss's focusing exponent (the paper's 2).
        channels, code: the network's widths per level and at the bottom.
        threads: torch CPU threads.
        count, val_count: samples the data is made with when ``--data`` is not given.
    """

    steps: int = Field(2000, ge=1)
    batch_size: int = Field(8, ge=1)
    learning_rate: float = Field(2e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    gamma: float = Field(2.0, ge=0)
    channels: tuple[int, ...] = (8, 16, 32, 64)
    code: int = Field(96, ge=1)
    threads: int = Field(2, ge=1)
    count: int = Field(3000, ge=1)
    val_count: int = Field(200, ge=0)


def grid_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean grids (1 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = int((a | b).sum())
    return float((a & b).sum() / union) if union else 1.0


def _symmetry(torch, x, y, rng):
    """One of the cube's 48 symmetries applied to the spatial axes of x (B, C, G, G, G) and y (B, G, G, G)."""
    perm = rng.permutation(3)
    x = x.permute(0, 1, *(2 + perm))
    y = y.permute(0, *(1 + perm))
    flips = [k for k in range(3) if rng.random() < 0.5]
    if flips:
        x = torch.flip(x, [2 + k for k in flips])
        y = torch.flip(y, [1 + k for k in flips])
    return x.contiguous(), y.contiguous()


THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _validate(net, val: dict, batch: int = 16) -> dict:
    """On the validation grids (training shapes held out): the occupancy threshold with the best
    mean IoU of the merged completion (the class-averaged loss weighs the rare occupied voxels
    as much as the empty ones, so 0.5 fills too much), and at it the IoU with the true
    occupancy of the observed surface alone and of the completion, and the share of the true
    occupancy each holds (completeness).
    """
    import torch

    from demograsp.volume_grid import SURFACE
    from teacher.completion import merge

    net.eval()
    probabilities = []
    with torch.inference_mode():
        for a in range(0, len(val["observed"]), batch):
            x = torch.from_numpy(val["observed"][a : a + batch].astype(np.float32))
            probabilities.extend(torch.sigmoid(net(x))[:, 0].numpy())
    net.train()
    truths = [val["occupancy"][k] > 0 for k in range(len(probabilities))]
    fields = [merge(p, val["observed"][k]) for k, p in enumerate(probabilities)]
    by_threshold = {t: float(np.mean([grid_iou(f > t, g) for f, g in zip(fields, truths)])) for t in THRESHOLDS}
    threshold = max(by_threshold, key=by_threshold.get)
    seen = [val["observed"][k][SURFACE] > 0 for k in range(len(fields))]
    done = [f > threshold for f in fields]

    def recall(a, b):
        return float((a & b).sum() / max(b.sum(), 1))

    return {
        "samples": len(fields),
        "threshold": threshold,
        "iou_by_threshold": {str(t): round(v, 4) for t, v in by_threshold.items()},
        "iou_observed": round(float(np.mean([grid_iou(s, g) for s, g in zip(seen, truths)])), 4),
        "iou_completed": round(by_threshold[threshold], 4),
        "completeness_observed": round(float(np.mean([recall(s, g) for s, g in zip(seen, truths)])), 4),
        "completeness_completed": round(float(np.mean([recall(d, g) for d, g in zip(done, truths)])), 4),
    }


def train_completion(
    data_dir: Path,
    out_dir: Path,
    seed: int = 0,
    config: CompletionTrainingConfig = CompletionTrainingConfig(),
    log=print,
    data_source: dict | None = None,
    show_progress: bool = True,
) -> dict:
    """Train on ``data_dir`` (format ``demograsp-completion-data``), write weights and manifest to ``out_dir``."""
    import hashlib
    import os

    import torch

    import demograsp
    from demograsp.progress import progress_bar
    from teacher.completion import WEIGHTS_FORMAT, CompletionNet, focal_loss

    torch.manual_seed(seed)
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(seed)
    train = _read_data(data_dir, "train")
    val = _read_data(data_dir, "val") if (Path(data_dir) / "val.npz").is_file() else None
    grid = int(train["manifest"]["grid"])
    network = {"in_channels": 2, "channels": list(config.channels), "code": config.code}
    net = CompletionNet(**network)
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.learning_rate, total_steps=config.steps)
    n = len(train["observed"])
    log(f"train-completion: {n} training grids of {grid}^3, {config.steps} steps of {config.batch_size}")
    started = time.perf_counter()
    losses = []
    order = rng.permutation(n)
    cursor = 0
    net.train()
    with progress_bar(config.steps, "train-completion", unit="step", enabled=show_progress) as bar:
        for step in range(config.steps):
            if cursor + config.batch_size > n:
                order, cursor = rng.permutation(n), 0
            pick = np.sort(order[cursor : cursor + config.batch_size])
            cursor += config.batch_size
            x = torch.from_numpy(train["observed"][pick].astype(np.float32))
            y = torch.from_numpy(train["occupancy"][pick].astype(np.float32))
            x, y = _symmetry(torch, x, y, rng)
            loss = focal_loss(net(x)[:, 0], y, config.gamma)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            losses.append(float(loss))
            bar.update(1)
            if step % 50 == 0:
                bar.set_description(f"train-completion loss {np.mean(losses[-50:]):.4f}")
    seconds = time.perf_counter() - started
    validation = _validate(net, val) if val is not None else {}
    log(f"train-completion: validation {validation}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    weights = out_dir / "completion.pt"
    tmp = weights.with_suffix(".pt.tmp")
    torch.save(net.state_dict(), tmp)
    os.replace(tmp, weights)
    digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    data_manifest = train["manifest"]
    manifest = {
        "format": WEIGHTS_FORMAT,
        "format_version": 1,
        "weights": weights.name,
        "weights_sha256": digest,
        "weights_bytes": weights.stat().st_size,
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "grid": grid,
        "threshold": validation.get("threshold", 0.5),
        "channels_in": ["surface", "free"],
        "network": network,
        "seed": seed,
        "training": config.model_dump(mode="json"),
        "data": {
            **(data_source or {"dir": str(data_dir)}),
            "split": data_manifest.get("split"),
            "seed": data_manifest.get("seed"),
            "subsets": data_manifest.get("subsets"),
            "config": data_manifest.get("config"),
        },
        "validation": validation,
        "timing": {
            "train_s": round(seconds, 1),
            "samples_per_s": round(config.steps * config.batch_size / seconds, 2),
            "final_loss": round(float(np.mean(losses[-100:])), 5),
        },
        "machine": {"torch_threads": config.threads, "cpu_count": os.cpu_count()},
        "software": f"demograsp {demograsp.__version__}, torch {torch.__version__}",
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out_dir / "completion.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def _read_data(folder: Path, subset: str) -> dict:
    """A subset of completion data as arrays (the format of ``demograsp sim make-completion-data``)."""
    from demograsp.errors import FormatError

    folder = Path(folder)
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        data = np.load(folder / f"{subset}.npz")
    except (OSError, ValueError) as exc:
        raise FormatError(f"{folder}: not completion training data ({exc})") from None
    if manifest.get("format") != "demograsp-completion-data":
        raise FormatError(f"{folder}: format {manifest.get('format')!r}, expected 'demograsp-completion-data'")
    g = int(manifest["grid"])
    n = len(data["shape"])
    return {
        "observed": np.unpackbits(data["observed"], axis=1)[:, : 2 * g**3].reshape(n, 2, g, g, g),
        "occupancy": np.unpackbits(data["occupancy"], axis=1)[:, : g**3].reshape(n, g, g, g),
        "shape": data["shape"],
        "fraction": data["fraction"],
        "manifest": manifest,
    }


def _default_data_dir(seed: int, count: int, val_count: int) -> Path:
    import os

    from platformdirs import user_cache_path

    root = Path(os.environ["DEMOGRASP_CACHE"]) if os.environ.get("DEMOGRASP_CACHE") else None
    root = root or user_cache_path("demograsp", appauthor=False)
    return root / "training_data" / f"completion-seed{seed}-{count}-{val_count}"


def _make_data(out: Path, seed: int, count: int, val_count: int, workers: int, log) -> None:
    """Run ``demograsp sim make-completion-data`` as a subprocess (the teacher never imports the sim)."""
    import subprocess
    import sys

    from demograsp.errors import DemoGraspError

    split = Path(__file__).resolve().parent / "data" / "split.json"
    command = [
        sys.executable,
        "-m",
        "demograsp.cli",
        "sim",
        "make-completion-data",
        "--out",
        str(out),
        "--count",
        str(count),
        "--val-count",
        str(val_count),
        "--seed",
        str(seed),
        "--split",
        str(split),
        "--workers",
        str(workers),
    ]
    log(f"train-completion: no --data; making it: {' '.join(command[2:])}")
    if subprocess.run(command).returncode != 0:
        raise DemoGraspError("making the completion training data failed; see above")


def _run(args: argparse.Namespace) -> int:
    import sys

    from demograsp.errors import InputError

    updates = {
        k: v
        for k, v in (("steps", args.steps), ("batch_size", args.batch_size), ("count", args.count))
        if v is not None
    }
    if args.val_count is not None:
        updates["val_count"] = args.val_count
    if args.count is not None and args.count < 1:
        raise InputError(f"--count {args.count}: need at least one training sample")
    config = CompletionTrainingConfig.model_validate({**CompletionTrainingConfig().model_dump(), **updates})

    def log(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    data = args.data
    if data is None:
        data = _default_data_dir(args.seed, config.count, config.val_count)
        source = {
            "dir": str(data),
            "made_by": f"demograsp sim make-completion-data --count {config.count} --val-count {config.val_count} "
            f"--seed {args.seed} --split teacher/data/split.json",
        }
        if not (data / "manifest.json").is_file():
            _make_data(data, args.seed, config.count, config.val_count, args.workers, log)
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
