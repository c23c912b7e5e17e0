"""``demograsp teacher train-completion``: train the shape-completion U-Net from scratch.

Data: ``demograsp sim make-completion-data`` (partial demonstrations of the split's
training shapes, ``teacher/data/split.json``; never an evaluation object), made in a
subprocess when ``--data`` is not given (the teacher never imports the sim). Training: the
class-averaged focal loss (:func:`teacher.completion.focal_loss`), AdamW with a one-cycle
schedule, every grid turned by a random one of the cube's 48 symmetries (input and target
together: a mirrored demonstration is a demonstration of the mirrored shape). Writes
``completion.pt`` and ``completion.json`` (the manifest: data, seed, settings, validation).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from pydantic import Field

from demograsp.config import Section

__all__ = ["CompletionTrainingConfig", "train_completion", "grid_iou"]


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
