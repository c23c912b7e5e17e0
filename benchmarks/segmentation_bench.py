"""Segmentation benchmark: the shipped segmenter on demonstrations of evaluation objects.

Usage: python benchmarks/segmentation_bench.py [--objects a,b] [--seeds 0,1] [--grasps side,top]
       [--frames 60] [--weights teacher/weights/segmenter.pt] [--json out/segmentation_bench.json]

For every object (default: the built-ins mug, duck, block, lego and the YCB objects
YcbMustardBottle, YcbPowerDrill, YcbCrackerBox, YcbTomatoSoupCan from ../shared/objects/ycb;
none of them is ever in the segmenter's training data, see teacher/data/split.json), every
grasp kind and every seed, a demonstration is recorded with ``demograsp sim record-demo``
(default, i.e. drawn, appearance: hand size, skin, sleeve, light, background; depth noise
on; ``--frames`` frames over one whole turn), and the segmenter labels every frame; then the
teacher's colour correction (``teacher/mask_colour.py``: the demonstration's own colour
histograms of hand and object) runs over the demonstration's frames, as ``demograsp teach``
does before fusion. IoU of the object and of the hand (with forearm) against gt/mask are
summed over all frames of an object (intersection / union of all its pixels) and also
averaged per frame, for the masks the teacher uses (network + colour, the headline) and for
the network alone (``*_network``). Time per
640x480 frame is measured for single-frame ``predict`` and batched ``predict_many``.
Object/grasp pairs the simulated hand cannot hold are listed as skipped.

``--teach`` also teaches every demonstration with the whole teacher (``teacher.pipeline.Teacher``,
as ``demograsp teach`` runs it, nothing stored) and measures its final masks
(``TeachResult.labels``: after the hand fit, corrected by the fitted hand,
``teacher/hand_masks.py``) the same way (``*_taught``); a demonstration the teacher refuses is
listed with its error and its frames count against nothing.

Prints a table per object and writes everything (seeds, sizes, machine) as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_OBJECTS = "mug,duck,block,lego,YcbMustardBottle,YcbPowerDrill,YcbCrackerBox,YcbTomatoSoupCan"


def record(out: Path, name: str, grasp: str, seed: int, frames: int, object_dirs: list[Path]) -> dict | None:
    """Record one demonstration with the real command; None when the hand cannot hold the object so."""
    command = [sys.executable, "-m", "demograsp.cli", "sim", "record-demo", "--out", str(out), "--object", name]
    command += ["--grasp", grasp, "--seed", str(seed), "--frames", str(frames), "--json"]
    for d in object_dirs:
        command += ["--object-dir", str(d)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        return {"error": result.stderr.strip().splitlines()[-1] if result.stderr.strip() else "failed"}
    return json.loads(result.stdout)


def evaluate(segmenter, folder, colour_config) -> dict:
    import numpy as np

    from teacher.mask_colour import relabel_by_colour

    inter = np.zeros(3)
    union = np.zeros(3)
    inter_net, union_net = np.zeros(3), np.zeros(3)
    per_frame = {1: [], 2: []}
    rgbs = [folder.color(k) for k in range(folder.frame_count)]
    depths = [folder.depth_m(k) for k in range(folder.frame_count)]
    truths = [folder.gt_mask(k) for k in range(folder.frame_count)]
    t0 = time.perf_counter()
    batched = segmenter.predict_many(rgbs, depths)
    batched_s = (time.perf_counter() - t0) / len(rgbs)
    single = []
    for rgb, depth in zip(rgbs[:10], depths[:10]):
        t0 = time.perf_counter()
        segmenter.predict(rgb, depth)
        single.append(time.perf_counter() - t0)
    network = np.stack([labels for labels, _ in batched])
    t0 = time.perf_counter()
    corrected, moved = relabel_by_colour(np.stack(rgbs), network, colour_config)
    colour_s = time.perf_counter() - t0
    for labels, net, truth in zip(corrected, network, truths):
        for c in range(3):
            i, u = ((labels == c) & (truth == c)).sum(), ((labels == c) | (truth == c)).sum()
            inter[c] += i
            union[c] += u
            if c and u:
                per_frame[c].append(i / u)
            inter_net[c] += ((net == c) & (truth == c)).sum()
            union_net[c] += ((net == c) | (truth == c)).sum()
    return {
        "frames": len(rgbs),
        "intersection": inter.tolist(),
        "union": union.tolist(),
        "intersection_network": inter_net.tolist(),
        "union_network": union_net.tolist(),
        "colour_relabel": moved.to_dict(),
        "ms_per_frame_colour": round(1000 * colour_s / len(rgbs), 2),
        "per_frame_iou_hand": [round(float(v), 4) for v in per_frame[1]],
        "per_frame_iou_object": [round(float(v), 4) for v in per_frame[2]],
        "ms_per_frame_batched": round(1000 * batched_s, 2),
        "ms_per_frame_single": [round(1000 * s, 2) for s in single],
    }


def evaluate_taught(folder, name: str) -> dict:
    """IoU sums of the teacher's final masks over the frames of ``folder`` (or its error)."""
    import numpy as np

    from demograsp.errors import InputError
    from teacher.config import TeacherConfig
    from teacher.pipeline import Teacher

    t0 = time.perf_counter()
    try:
        result = Teacher(TeacherConfig()).run(folder.root, name)
    except InputError as error:
        return {"taught_error": str(error)}
    inter, union = np.zeros(3), np.zeros(3)
    for k in range(folder.frame_count):
        labels, truth = result.labels[k], folder.gt_mask(k)
        for c in range(3):
            inter[c] += ((labels == c) & (truth == c)).sum()
            union[c] += ((labels == c) | (truth == c)).sum()
    return {
        "intersection_taught": inter.tolist(),
        "union_taught": union.tolist(),
        "object_pixels_on_fitted_hand": result.quality.get("object_pixels_on_fitted_hand"),
        "teach_s": round(time.perf_counter() - t0, 2),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default=DEFAULT_OBJECTS, help="comma-separated names (default: %(default)s)")
    parser.add_argument("--seeds", default="0,1", help="comma-separated record-demo seeds (default: %(default)s)")
    parser.add_argument("--grasps", default="side,top", help="grasp kinds (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=60, help="frames per demonstration (default: %(default)s)")
    parser.add_argument("--weights", type=Path, default=None, help="segmenter weights (default: the shipped ones)")
    parser.add_argument(
        "--no-colour", action="store_true", help="leave out the colour correction (headline = the network's masks)"
    )
    parser.add_argument(
        "--no-close-look",
        action="store_true",
        help="leave out the segmenter's second, closer look at the object (an ablation)",
    )
    parser.add_argument("--json", type=Path, default=Path("out/segmentation_bench.json"), help="where to write JSON")
    parser.add_argument(
        "--teach", action="store_true", help="also teach each demonstration and measure the teacher's final masks"
    )
    parser.add_argument(
        "--demos",
        type=Path,
        default=None,
        help="keep the recorded demonstrations in this folder, and reuse those already there",
    )
    args = parser.parse_args()

    import numpy as np
    import torch

    from demograsp.demo_folder import read_demo_folder
    from demograsp.paths import ycb_dir
    from teacher.mask_colour import MaskColourConfig
    from teacher.segmentation import Segmenter

    names = [n for n in args.objects.split(",") if n]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    grasps = [g for g in args.grasps.split(",") if g]
    ycb = ycb_dir()
    dirs = [ycb] if ycb else []
    if ycb is None:
        skipped_ycb = [n for n in names if n.startswith("Ycb")]
        names = [n for n in names if not n.startswith("Ycb")]
        print(f"note: ../shared/objects/ycb is absent: {', '.join(skipped_ycb)} skipped", file=sys.stderr)
    segmenter = Segmenter.load(args.weights)
    if args.no_close_look:
        segmenter.config = segmenter.config.model_copy(update={"close_look": False})
    work = args.demos or Path(tempfile.mkdtemp(prefix="segbench_"))
    work.mkdir(parents=True, exist_ok=True)
    runs, skipped = [], []
    started = time.perf_counter()
    for name in names:
        for grasp in grasps:
            for seed in seeds:
                out = work / f"{name}_{grasp}_{seed}_{args.frames}"
                reuse = (out / "meta.json").is_file()
                summary = {"reused": True} if reuse else record(out, name, grasp, seed, args.frames, dirs)
                if "error" in summary:
                    skipped.append({"object": name, "grasp": grasp, "seed": seed, "why": summary["error"]})
                    print(f"  {name} {grasp} seed {seed}: skipped ({summary['error'][:90]})", file=sys.stderr)
                    continue
                folder = read_demo_folder(out)
                info, _ = folder.gt()
                result = evaluate(segmenter, folder, MaskColourConfig(enabled=not args.no_colour))
                result.update(object=name, grasp=grasp, seed=seed, appearance=info["appearance"])
                if args.teach:
                    result.update(evaluate_taught(folder, name))
                runs.append(result)
                i, u = result["intersection"], result["union"]
                iou_o, iou_h = i[2] / max(u[2], 1), i[1] / max(u[1], 1)
                i, u = result["intersection_network"], result["union_network"]
                taught = ""
                if "intersection_taught" in result:
                    it, ut = result["intersection_taught"], result["union_taught"]
                    taught = f"taught {it[2] / max(ut[2], 1):.3f} / {it[1] / max(ut[1], 1):.3f} "
                elif "taught_error" in result:
                    taught = f"taught: refused ({result['taught_error'][:60]}) "
                print(
                    f"  {name} {grasp} seed {seed}: IoU object {iou_o:.3f} hand {iou_h:.3f} {taught}"
                    f"(network alone {i[2] / max(u[2], 1):.3f} / {i[1] / max(u[1], 1):.3f}) "
                    f"({info['appearance']['background']}, skin {info['appearance']['skin_tone']:.2f}, "
                    f"hand {info['appearance']['hand_length_m']:.3f} m)",
                    file=sys.stderr,
                    flush=True,
                )
    total_s = time.perf_counter() - started
    rows = []
    for name in names:
        mine = [r for r in runs if r["object"] == name]
        if not mine:
            continue
        inter = np.sum([r["intersection"] for r in mine], axis=0)
        union = np.sum([r["union"] for r in mine], axis=0)
        inter_net = np.sum([r["intersection_network"] for r in mine], axis=0)
        union_net = np.sum([r["union_network"] for r in mine], axis=0)
        rows.append(
            {
                "object": name,
                "demos": len(mine),
                "frames": sum(r["frames"] for r in mine),
                "iou_object": round(float(inter[2] / max(union[2], 1)), 4),
                "iou_hand": round(float(inter[1] / max(union[1], 1)), 4),
                "iou_object_network": round(float(inter_net[2] / max(union_net[2], 1)), 4),
                "iou_hand_network": round(float(inter_net[1] / max(union_net[1], 1)), 4),
                "mean_frame_iou_object": round(float(np.mean([v for r in mine for v in r["per_frame_iou_object"]])), 4),
                "mean_frame_iou_hand": round(float(np.mean([v for r in mine for v in r["per_frame_iou_hand"]])), 4),
                "worst_frame_iou_object": round(float(min(v for r in mine for v in r["per_frame_iou_object"])), 4),
            }
        )
        taught = [r for r in mine if "intersection_taught" in r]
        if args.teach:
            inter_t = np.sum([r["intersection_taught"] for r in taught], axis=0) if taught else np.zeros(3)
            union_t = np.sum([r["union_taught"] for r in taught], axis=0) if taught else np.ones(3)
            rows[-1].update(
                demos_taught=len(taught),
                iou_object_taught=round(float(inter_t[2] / max(union_t[2], 1)), 4),
                iou_hand_taught=round(float(inter_t[1] / max(union_t[1], 1)), 4),
                # the colour-corrected masks over the same (taught) demonstrations, to compare with
                iou_object_same_demos=round(
                    float(
                        np.sum([r["intersection"][2] for r in taught]) / max(np.sum([r["union"][2] for r in taught]), 1)
                    ),
                    4,
                ),
                iou_hand_same_demos=round(
                    float(
                        np.sum([r["intersection"][1] for r in taught]) / max(np.sum([r["union"][1] for r in taught]), 1)
                    ),
                    4,
                ),
            )
    single = [v for r in runs for v in r["ms_per_frame_single"]]
    batched = [r["ms_per_frame_batched"] for r in runs]
    machine = {
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "threads": segmenter.config.threads,
    }
    print(f"\nmachine: {machine['cpus']} CPUs, {machine['platform']}, torch {machine['torch']}")
    print(
        f"segmentation of demonstrations of evaluation objects: seeds {seeds}, grasps {grasps}, "
        f"{args.frames} frames per demonstration (every frame evaluated), drawn appearance, depth noise on"
    )
    print("IoU: the teacher's masks (network + colour correction); net: the network alone")
    print(
        f"{'object':<18} {'demos':>5} {'frames':>6} {'IoU obj':>8} {'IoU hand':>8} {'net obj':>8} {'net hand':>8} "
        f"{'frame obj':>9} {'worst':>6}"
    )
    for r in rows:
        print(
            f"{r['object']:<18} {r['demos']:5d} {r['frames']:6d} {r['iou_object']:8.3f} {r['iou_hand']:8.3f} "
            f"{r['iou_object_network']:8.3f} {r['iou_hand_network']:8.3f} "
            f"{r['mean_frame_iou_object']:9.3f} {r['worst_frame_iou_object']:6.3f}"
        )
    if args.teach and rows:
        print("\nthe teacher's final masks (after the hand fit), on the demonstrations it taught:")
        print(f"{'object':<18} {'taught':>6} {'IoU obj':>8} {'IoU hand':>8} {'before':>8} {'before':>8}")
        for r in rows:
            print(
                f"{r['object']:<18} {r['demos_taught']:6d} {r['iou_object_taught']:8.3f} {r['iou_hand_taught']:8.3f} "
                f"{r['iou_object_same_demos']:8.3f} {r['iou_hand_same_demos']:8.3f}"
            )
    if rows:
        mean = {
            k: statistics.mean(r[k] for r in rows)
            for k in ("iou_object", "iou_hand", "iou_object_network", "iou_hand_network")
        }
        print(
            f"{'mean of objects':<18} {'':5} {'':6} {mean['iou_object']:8.3f} {mean['iou_hand']:8.3f} "
            f"{mean['iou_object_network']:8.3f} {mean['iou_hand_network']:8.3f}"
        )
    if single:
        print(
            f"time per 640x480 frame: {statistics.median(single):.1f} ms single (median of {len(single)}), "
            f"{statistics.median(batched):.1f} ms batched (median over demonstrations)"
        )
    for s in skipped:
        print(f"skipped: {s['object']} {s['grasp']} seed {s['seed']}: {s['why'][:100]}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(
        json.dumps(
            {
                "benchmark": "segmentation",
                "machine": machine,
                "weights": str(args.weights or "teacher/weights/segmenter.pt"),
                "weights_sha256": segmenter.manifest.get("weights_sha256"),
                "colour_correction": not args.no_colour,
                "close_look": segmenter.config.close_look,
                "taught": args.teach,
                "seeds": seeds,
                "grasps": grasps,
                "frames_per_demo": args.frames,
                "summary": rows,
                "ms_per_frame_single_median": statistics.median(single) if single else None,
                "ms_per_frame_batched_median": statistics.median(batched) if batched else None,
                "skipped": skipped,
                "runs": runs,
                "total_s": round(total_s, 1),
            },
            indent=1,
        )
    )
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
