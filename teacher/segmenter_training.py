"""``demograsp teacher train-segmenter``: train the hand / object segmenter from rendered training data.

The data comes from ``demograsp sim make-training-data --task segmentation`` (training
shapes of ``teacher/data/split.json`` held by varied hands; never an evaluation object),
run as a subprocess when ``--data`` is not given: the teacher never imports the simulator.
Each frame is cropped as at inference (:func:`teacher.segmentation.crop_box`, and where the
segmenter looks closer also :func:`teacher.segmentation.close_box` about the true object pixels)
into slightly larger pre-crops kept in memory; every training step resamples jittered crops of it
(scale, shift, rotation) with colour and depth jitter, and the network is trained with
cross-entropy plus a soft IoU (Dice) term. The result is ``segmenter.pt`` (a state dict,
loaded with ``weights_only=True``) and ``segmenter.json`` (data, seed, settings, hash,
validation IoU measured through the full inference path at full resolution).

Everything is seeded (data order, jitter, initial weights); on one machine, with the same
thread count, the same seed gives the same weights as far as PyBullet and torch's CPU kernels
are deterministic (the manifest says what was used).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

__all__ = ["add_train_segmenter_command", "train_segmenter", "load_frames", "iou"]

DATA_FORMAT = "demograsp-training-data"
DATA_VERSION = 2  # the data maker's format_version this trainer expects (2: skin-coloured objects too)


def iou(predicted, truth, label: int) -> float:
    """Intersection over union of one label (1.0 when neither has it)."""
    import numpy as np

    p, t = np.asarray(predicted) == label, np.asarray(truth) == label
    union = int((p | t).sum())
    return float((p & t).sum() / union) if union else 1.0


def _read_sample(job):
    """Pre-crops of every frame of one sample folder (runs in a loader process): the first crop's
    and, where the segmenter looks closer (``close_look``), the close square's about the true
    object pixels (:func:`teacher.segmentation.close_box`), each tagged with its view (0, 1).
    """
    import numpy as np
    import torch

    from demograsp.demo_folder import read_demo_folder
    from teacher.segmentation import CropBox, SegmenterConfig, close_box, crop_box, crop_grid

    folder_path, seg_dump, pre_crop, size = job
    seg = SegmenterConfig.model_validate(seg_dump)
    folder = read_demo_folder(Path(folder_path))
    out = []
    for k in range(folder.frame_count):
        rgb, depth, mask = folder.color(k), folder.depth_m(k), folder.gt_mask(k)
        planes = torch.from_numpy(np.concatenate([rgb, depth[..., None], mask[..., None]], axis=2)).permute(2, 0, 1)
        planes = planes.float()[None]
        box = crop_box(depth, seg)
        views = [(0, box)]
        if seg.close_look:
            close = close_box(mask, box, seg)
            if close is not None:
                views.append((1, close))
        for view, b in views:
            grow = b.side * (pre_crop - 1.0) / 2.0
            pre = CropBox(b.u0 - grow, b.v0 - grow, b.side * pre_crop, b.near_m, b.far_m)
            grid = crop_grid([pre], size, rgb.shape[1], rgb.shape[0])
            rgb_c = torch.nn.functional.grid_sample(planes[:, :3], grid, mode="bilinear", align_corners=False)
            rest = torch.nn.functional.grid_sample(planes[:, 3:], grid, mode="nearest", align_corners=False)
            out.append(
                (
                    rgb_c[0].round().clamp(0, 255).to(torch.uint8).numpy(),
                    rest[0, 0].numpy().astype(np.float16),
                    rest[0, 1].round().to(torch.uint8).numpy(),
                    b.near_m,
                    view,
                )
            )
    return out


def load_frames(data_dir: Path, subset: str, seg, config) -> dict:
    """Every frame of a subset as in-memory pre-crops (a frame's first crop and its close look's
    each one entry): rgb (N, 3, P, P) uint8, depth (N, P, P) float16 metres, labels (N, P, P)
    uint8, near (N,) metres, view (N,) 0 first crop / 1 close look.

    Raises:
        FormatError: ``data_dir`` is not training data made for segmentation.
    """
    from concurrent.futures import ProcessPoolExecutor

    import numpy as np

    from demograsp.errors import FormatError

    manifest = _data_manifest(data_dir)
    jobs = [
        (str(Path(data_dir) / s["folder"]), seg.model_dump(mode="json"), config.pre_crop, config.pre_crop_px)
        for s in manifest["samples"]
        if s["subset"] == subset
    ]
    if not jobs:
        raise FormatError(f"training data {data_dir}: no {subset} samples")
    if config.loader_workers > 1:
        with ProcessPoolExecutor(max_workers=config.loader_workers) as pool:
            frames = [f for sample in pool.map(_read_sample, jobs, chunksize=8) for f in sample]
    else:
        frames = [f for job in jobs for f in _read_sample(job)]
    return {
        "rgb": np.stack([f[0] for f in frames]),
        "depth": np.stack([f[1] for f in frames]),
        "labels": np.stack([f[2] for f in frames]),
        "near": np.array([f[3] for f in frames], dtype=np.float32),
        "view": np.array([f[4] for f in frames], dtype=np.uint8),
    }


def _data_manifest(data_dir: Path) -> dict:
    from demograsp.errors import FormatError, NotFoundError

    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        raise NotFoundError(
            f"--data {data_dir}: no manifest.json; make the data with `demograsp sim make-training-data`"
        )
    manifest = json.loads(path.read_text())
    if manifest.get("format") != DATA_FORMAT or manifest.get("task") != "segmentation":
        raise FormatError(f"--data {data_dir}: not segmentation training data ({manifest.get('format')})")
    if manifest.get("format_version") != DATA_VERSION:
        raise FormatError(
            f"--data {data_dir}: made by an older `demograsp sim make-training-data` (format version "
            f"{manifest.get('format_version')}, this trainer needs {DATA_VERSION}); make the data again"
        )
    return manifest


def _soft_dice(logits, target):
    import torch
    import torch.nn.functional as F

    prob = torch.softmax(logits, dim=1)[:, 1:]
    onehot = F.one_hot(target, 3).permute(0, 3, 1, 2).float()[:, 1:]
    inter = (prob * onehot).sum(dim=(0, 2, 3))
    union = (prob + onehot).sum(dim=(0, 2, 3))
    return (1.0 - (2.0 * inter + 1.0) / (union + 1.0)).mean()


def _batch(frames: dict, index, seg, cfg, rng, augment: bool = True):
    """Network inputs and labels of frames ``index`` (jittered and colour-augmented when ``augment``)."""
    import numpy as np
    import torch

    from teacher.segmentation import CropBox, sample_crops

    size = cfg.pre_crop_px
    side = size / cfg.pre_crop
    boxes = [CropBox((size - side) / 2.0, (size - side) / 2.0, side, float(frames["near"][i])) for i in index]
    rgb = torch.from_numpy(frames["rgb"][index]).float()
    depth = torch.from_numpy(frames["depth"][index].astype(np.float32))[:, None]
    labels = torch.from_numpy(frames["labels"][index]).float()[:, None]
    jitter = None
    if augment:
        b = len(index)
        jitter = np.stack(
            [
                rng.uniform(*cfg.scale_jitter, b),
                rng.uniform(-cfg.shift_jitter, cfg.shift_jitter, b),
                rng.uniform(-cfg.shift_jitter, cfg.shift_jitter, b),
                rng.uniform(-cfg.rotation_jitter_rad, cfg.rotation_jitter_rad, b),
            ],
            axis=1,
        )
        near = np.array([box.near_m for box in boxes]) + rng.uniform(-cfg.near_jitter_m, cfg.near_jitter_m, b)
        boxes = [CropBox(box.u0, box.v0, box.side, float(n)) for box, n in zip(boxes, near)]
    x, y = sample_crops(rgb, depth, boxes, seg, jitter, labels)
    if augment:
        # colour: per-channel gain and offset, a global contrast change, pixel noise
        j = cfg.colour_jitter
        gain = torch.from_numpy(rng.uniform(1 - j, 1 + j, (b, 3, 1, 1))).float()
        offset = torch.from_numpy(rng.uniform(-j / 2, j / 2, (b, 3, 1, 1))).float()
        noise = torch.from_numpy(rng.normal(0.0, 0.015, x[:, :3].shape)).float()
        x = torch.cat([(x[:, :3] + 0.5) * gain + offset - 0.5 + noise, x[:, 3:]], dim=1)
    return x, y


def _validate_full(net, seg, data_dir: Path, manifest: dict, limit: int | None = None) -> dict:
    """IoU per label through the whole inference path (crop, network, full-resolution labels) on
    the validation frames, against their ground-truth masks.
    """
    import numpy as np

    from demograsp.demo_folder import read_demo_folder
    from teacher.segmentation import Segmenter

    segmenter = Segmenter(net, seg)
    inter = np.zeros(3)
    union = np.zeros(3)
    frames = 0
    for sample in manifest["samples"]:
        if sample["subset"] != "val":
            continue
        folder = read_demo_folder(Path(data_dir) / sample["folder"])
        for k in range(folder.frame_count):
            labels, _ = segmenter.predict(folder.color(k), folder.depth_m(k))
            truth = folder.gt_mask(k)
            for c in range(3):
                inter[c] += ((labels == c) & (truth == c)).sum()
                union[c] += ((labels == c) | (truth == c)).sum()
            frames += 1
            if limit is not None and frames >= limit:
                break
    names = ("background", "hand", "object")
    return {"frames": frames, **{f"iou_{n}": round(float(inter[c] / max(union[c], 1)), 4) for c, n in enumerate(names)}}


def train_segmenter(
    data_dir: Path,
    out_dir: Path,
    seed: int = 0,
    config=None,
    segmenter=None,
    log=print,
    data_source: dict | None = None,
    init: Path | None = None,
    command: str | None = None,
    close_look: bool | None = None,
) -> dict:
    """Train on ``data_dir``, write ``out_dir/segmenter.pt`` and ``segmenter.json``; returns the manifest.

    Args:
        config: a :class:`teacher.segmentation.SegmenterTrainingConfig` (default: its defaults).
        segmenter: a :class:`teacher.segmentation.SegmenterConfig` (default: its defaults).
        init: weights (with their manifest beside them) to start from instead of random ones;
            their network settings are used, and the new manifest keeps theirs under
            ``initialised_from`` (the whole chain of trainings, so each can be run again).
        command: the command line that ran this training (kept in the manifest).
        close_look: train (and infer) with the close look or without it, whatever the network
            settings (``segmenter``'s, or ``init``'s) say; None keeps theirs.

    Raises:
        NotFoundError, FormatError: ``init`` is missing, or not segmenter weights with a manifest.
    """
    import hashlib
    import os
    import platform
    import time

    import numpy as np
    import torch

    import demograsp
    from teacher.segmentation import (
        MANIFEST_FORMAT,
        MANIFEST_VERSION,
        SegmenterConfig,
        SegmenterTrainingConfig,
        build_segnet,
    )

    start = None
    if init is not None:
        from teacher.segmentation import Segmenter

        start = Segmenter.load(Path(init))  # checks the weights against their manifest
        seg = start.config
    else:
        seg = segmenter if segmenter is not None else SegmenterConfig()
    if close_look is not None:
        seg = seg.model_copy(update={"close_look": close_look})
    config = config if config is not None else SegmenterTrainingConfig()
    torch.set_num_threads(config.threads)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(seed)
    data_manifest = _data_manifest(data_dir)
    started = time.perf_counter()
    train = load_frames(data_dir, "train", seg, config)
    val = load_frames(data_dir, "val", seg, config)
    n_train = len(train["near"])
    loading_s = time.perf_counter() - started
    log(
        f"train-segmenter: {n_train} training and {len(val['near'])} validation crops read in {loading_s:.0f} s "
        f"({int(train['view'].sum())} and {int(val['view'].sum())} of them close looks)"
    )
    net = build_segnet(seg)
    if start is not None:
        net.load_state_dict(start.net.state_dict())
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.learning_rate, total_steps=config.steps)
    weights = torch.tensor(config.class_weights, dtype=torch.float32)
    order = np.concatenate(
        [rng.permutation(n_train) for _ in range(math.ceil(config.steps * config.batch_size / n_train))]
    )
    train_started = time.perf_counter()
    history = []
    net.train()
    for step in range(config.steps):
        index = np.sort(order[step * config.batch_size : (step + 1) * config.batch_size])
        x, y = _batch(train, index, seg, config, rng)
        logits = net(x)
        loss = torch.nn.functional.cross_entropy(logits, y, weight=weights) + config.dice_weight * _soft_dice(logits, y)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        if (step + 1) % max(config.steps // 12, 1) == 0 or step + 1 == config.steps:
            val_iou = _validate_crops(net, val, seg, config)
            history.append({"step": step + 1, "loss": round(loss.item(), 4), **val_iou})
            rate = (step + 1) * config.batch_size / (time.perf_counter() - train_started)
            log(
                f"train-segmenter: step {step + 1}/{config.steps} loss {loss.item():.3f} "
                f"val IoU hand {val_iou['iou_hand']:.3f} object {val_iou['iou_object']:.3f} ({rate:.1f} crops/s)"
            )
            net.train()
    training_s = time.perf_counter() - train_started
    net.eval()
    full = _validate_full(net, seg, data_dir, data_manifest)
    log(f"train-segmenter: full-resolution validation IoU hand {full['iou_hand']:.3f} object {full['iou_object']:.3f}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    weights_path = out_dir / "segmenter.pt"
    torch.save({k: v.detach().clone() for k, v in net.state_dict().items()}, weights_path)
    digest = hashlib.sha256(weights_path.read_bytes()).hexdigest()
    manifest = {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "weights": weights_path.name,
        "weights_sha256": digest,
        "weights_bytes": weights_path.stat().st_size,
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "labels": {"background": 0, "hand": 1, "object": 2},
        "seed": seed,
        "trained_by": command,
        "segmenter": seg.model_dump(mode="json"),
        "training": config.model_dump(mode="json"),
        "data": {
            **(data_source or {"dir": str(data_dir)}),
            "manifest_sha256": hashlib.sha256((Path(data_dir) / "manifest.json").read_bytes()).hexdigest(),
            "task": data_manifest["task"],
            "data_seed": data_manifest["seed"],
            "split": data_manifest["split"],
            "frames": data_manifest["frames"],
            "samples": len(data_manifest["samples"]),
            "generation_seconds": data_manifest["seconds"],
            "evaluation_objects_excluded": data_manifest["evaluation_objects_excluded"],
        },
        "validation": {"full_resolution": full, "history": history},
        "initialised_from": _provenance(start.manifest) if start is not None else None,
        "timing": {
            "loading_s": round(loading_s, 1),
            "training_s": round(training_s, 1),
            "crops_per_s": round(config.steps * config.batch_size / training_s, 1),
        },
        "machine": {
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "torch": torch.__version__,
            "threads": config.threads,
            "python": platform.python_version(),
        },
        "software": f"demograsp {demograsp.__version__}",
        "reproducibility": "seeded data order, jitter and initial weights, torch deterministic algorithms; the same "
        "seed, data and thread count give the same weights on the same machine and torch build (CPU kernels may "
        "differ across CPUs)",
    }
    (out_dir / "segmenter.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def _provenance(manifest: dict) -> dict:
    """What a later training keeps of the manifest of the weights it started from."""
    keep = ("weights_sha256", "seed", "trained_by", "segmenter", "training", "data", "validation", "initialised_from")
    out = {k: manifest.get(k) for k in keep}
    out["validation"] = (manifest.get("validation") or {}).get("full_resolution")
    return out


def _validate_crops(net, val: dict, seg, config) -> dict:
    """IoU per label on the validation pre-crops at network resolution (quick, during training)."""
    import numpy as np
    import torch

    net.eval()
    inter, union = np.zeros(3), np.zeros(3)
    with torch.inference_mode():
        for start in range(0, len(val["near"]), 32):
            index = np.arange(start, min(start + 32, len(val["near"])))
            x, y = _batch(val, index, seg, config, None, augment=False)
            pred = net(x).argmax(1)
            for c in range(3):
                inter[c] += ((pred == c) & (y == c)).sum().item()
                union[c] += ((pred == c) | (y == c)).sum().item()
    return {"iou_hand": round(inter[1] / max(union[1], 1), 4), "iou_object": round(inter[2] / max(union[2], 1), 4)}


def _run(args: argparse.Namespace) -> int:
    import sys

    from demograsp.errors import InputError
    from teacher.segmentation import SegmenterTrainingConfig
    from teacher.training_cache import default_data_dir, make_data, training_config

    config = SegmenterTrainingConfig()
    pairs = (("steps", args.steps), ("batch_size", args.batch_size), ("learning_rate", args.learning_rate))
    updates = {k: v for k, v in pairs if v is not None}
    if updates:
        config = training_config(SegmenterTrainingConfig, updates)
    if args.count is not None and args.count < 1:
        raise InputError(f"--count {args.count}: need at least one training frame")
    if args.init is not None and not Path(args.init).is_file():  # before any data is made
        raise InputError(f"--init {args.init}: no such weights file (a segmenter.pt with its segmenter.json beside it)")
    count = args.count or config.count
    val_count = args.val_count if args.val_count is not None else config.val_count

    def log(text: str) -> None:
        if not args.json:
            print(text, file=sys.stderr, flush=True)

    data = args.data
    source = {"dir": str(data) if data else None, "made_by": None}
    if data is None:
        data = default_data_dir("segmentation", args.seed, count, val_count, version=DATA_VERSION)
        made_by = (
            f"demograsp sim make-training-data --task segmentation --count {count} --val-count {val_count} "
            f"--seed {args.seed} --split teacher/data/split.json"
        )
        source = {"dir": str(data), "made_by": made_by}
        if not (data / "manifest.json").is_file():
            make_data(
                ["make-training-data", "--task", "segmentation"], data, args.seed, count, val_count, args.workers, log
            )
        else:
            log(f"train-segmenter: reusing the training data in {data}")
    elif not Path(data).is_dir():
        raise InputError(f"--data {data}: no such folder")
    flags = (
        ("--steps", args.steps),
        ("--batch-size", args.batch_size),
        ("--count", args.count),
        ("--val-count", args.val_count),
        ("--learning-rate", args.learning_rate),
        ("--init", args.init),
    )
    command = f"demograsp teacher train-segmenter --seed {args.seed}"
    command += "".join(f" {flag} {value}" for flag, value in flags if value is not None)
    if args.close_look is not None:
        command += " --close-look" if args.close_look else " --no-close-look"
    manifest = train_segmenter(
        Path(data),
        args.out,
        args.seed,
        config,
        log=log,
        data_source=source,
        init=args.init,
        command=command,
        close_look=args.close_look,
    )
    summary = {
        "weights": str(Path(args.out) / manifest["weights"]),
        "weights_bytes": manifest["weights_bytes"],
        "validation": manifest["validation"]["full_resolution"],
        "timing": manifest["timing"],
    }
    print(json.dumps(summary, indent=2) if args.json else f"train-segmenter: wrote {summary['weights']}: {summary}")
    return 0


def add_train_segmenter_command(group: argparse._SubParsersAction) -> None:
    """Add ``train-segmenter`` to the ``demograsp teacher`` command group."""
    from demograsp.cligroup import add_json_flag

    default_out = Path(__file__).resolve().parent / "weights"
    p = group.add_parser(
        "train-segmenter",
        help="train the hand / object segmenter from rendered training data (reproduces the shipped weights)",
        description="Train the compact RGB-D segmenter (background / hand with forearm / object) from scratch on "
        "renders of training shapes held by varied hands. Without --data, the data is made first by "
        "`demograsp sim make-training-data` (a subprocess), from teacher/data/split.json.",
    )
    p.add_argument("--data", type=Path, metavar="DIR", help="training data folder (default: make it, or reuse it)")
    p.add_argument("--out", type=Path, default=default_out, metavar="DIR", help="where segmenter.pt/.json go")
    p.add_argument("--seed", type=int, default=0, help="seed of the data and of the training (default: 0)")
    p.add_argument("--steps", type=int, help="optimiser steps (default: the training config's)")
    p.add_argument("--batch-size", type=int, help="crops per step (default: the training config's)")
    p.add_argument("--learning-rate", type=float, help="peak learning rate (default: the training config's)")
    p.add_argument(
        "--init",
        type=Path,
        metavar="WEIGHTS",
        help="start from these weights (segmenter.pt with its manifest) instead of random ones",
    )
    p.add_argument(
        "--close-look",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="train the segmenter's second, closer look at the object (crops about the true object pixels as well) "
        "or not (default: as --init's weights were trained, else on)",
    )
    p.add_argument("--count", type=int, help="training frames to make without --data (default: the config's)")
    p.add_argument("--val-count", type=int, help="validation frames to make without --data (default: the config's)")
    p.add_argument("--workers", type=int, default=2, help="processes making the data (default: %(default)s)")
    add_json_flag(p)
    p.set_defaults(func=_run)
