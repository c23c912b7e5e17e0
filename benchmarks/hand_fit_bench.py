"""Hand-fit benchmark: keypoint errors of ``teacher.hand_fit.fit_hand`` on recorded simulated demonstrations.

Usage: python benchmarks/hand_fit_bench.py [--objects a,b] [--grasps side,top] [--seed 0]
       [--frames 60] [--image-scale 0.5] [--json out/hand_fit_bench.json] [--keep DIR]

For every object (the built-ins and, when ../shared/objects/ycb is present, a few YCB
objects) and grasp kind, one demonstration is recorded with the demonstrator's default
appearance (``sim record-demo``: demonstration i has seed ``--seed + i``), its hand and
object depth are fused into the model frame (camera frame 0) with the ground-truth masks
and object poses (tests/teacher/hand_observations.py: the stand-in for segmentation and
fusion), and the hand is fitted. Errors are against gt/frames.npz ``keypoints_camera[0]``:
thumb tip (4), index tip (8), wrist (0), and the mean and max over all 21 keypoints, in mm.
Time per fit is wall and CPU seconds of ``fit_hand`` alone (the first fit of the process
also pays torch's one-time start-up). The target (issue 7): thumb tip, index tip and
wrist each within 10 mm; goal 5 mm.

Prints a table and writes it, with seeds, sizes, the fit's config and the machine, as JSON
(and the table as text beside it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BUILTIN = ("mug", "duck", "block", "lego")
YCB = ("YcbMustardBottle", "YcbPowerDrill", "YcbTomatoSoupCan", "YcbBanana")
TARGET_MM, GOAL_MM = 10.0, 5.0


def machine_info() -> dict:
    import platform

    import torch

    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "cpu": cpu,
        "torch": torch.__version__,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def _objects(names: list[str]) -> tuple[list[str], list[Path]]:
    from demograsp.paths import ycb_dir

    ycb = ycb_dir()
    dirs = [ycb] if ycb else []
    if names:
        return names, dirs
    found = list(BUILTIN)
    if ycb is None:
        print("note: ../shared/objects/ycb is absent: YCB objects skipped", file=sys.stderr)
    else:
        found += [n for n in YCB if (ycb / n / "model.urdf").is_file()]
    return found, dirs


def run_one(work: Path, name: str, grasp: str, seed: int, args, dirs, config) -> dict:
    import numpy as np

    from demograsp.geometry import rotation_angle
    from teacher.hand_fit import fit_hand
    from tests.teacher.hand_observations import keypoint_errors_mm, observation_from_demo, record

    demo = work / f"{name}_{grasp}_{seed}"
    t0 = time.perf_counter()
    record(demo, name, grasp, seed, frames=args.frames, image_scale=args.image_scale, object_dirs=tuple(dirs))
    record_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    observation, truth = observation_from_demo(demo)
    fuse_s = time.perf_counter() - t0
    cpu0, t0 = time.process_time(), time.perf_counter()
    fit = fit_hand(observation, config)
    fit_s, fit_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    errors = keypoint_errors_mm(fit.keypoints_model, truth)
    per_keypoint = (np.linalg.norm(fit.keypoints_model - truth.keypoints_model, axis=1) * 1000).round(2).tolist()
    winner = min((d for d in fit.initialisations if d.fine_loss is not None), key=lambda d: d.fine_loss)
    return {
        "object": name,
        "grasp": grasp,
        "seed": seed,
        "frames": args.frames,
        "image_scale": args.image_scale,
        "hand_points": int(len(observation.hand_points_m)),
        "object_points": int(len(observation.object_points_m)),
        "silhouettes": len(observation.silhouettes),
        "errors_mm": {k: round(v, 2) for k, v in errors.items()},
        "keypoint_errors_mm": per_keypoint,
        "rotation_error_deg": round(float(np.degrees(rotation_angle(fit.T_model_hand, truth.T_model_hand))), 2),
        "fit_s": round(fit_s, 3),
        "fit_cpu_s": round(fit_cpu_s, 3),
        "record_s": round(record_s, 2),
        "fuse_s": round(fuse_s, 2),
        "residual_mm": round(fit.residual_m * 1000, 2),
        "scale": round(fit.scale, 4),
        "finger_length": {k: round(v, 3) for k, v in fit.finger_length.items()},
        "hand_length_m": round(fit.hand_length_m, 4),
        "true_hand_length_m": truth.info.get("hand_length_m"),
        "winner": winner.label,
        "within_target": max(errors["thumb_tip"], errors["index_tip"], errors["wrist"]) < TARGET_MM,
    }


def format_table(rows: list[dict]) -> str:
    head = (
        f"{'object':<18} {'grasp':<5} {'seed':>4} {'thumb':>6} {'index':>6} {'wrist':>6} {'mean21':>6} {'max21':>6} "
        f"{'rot':>5} {'L m':>6} {'fit s':>6} {'cpu s':>6}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if "skipped" in r:
            lines.append(f"{r['object']:<18} {r['grasp']:<5} {r['seed']:>4}  skipped: {r['skipped']}")
            continue
        e = r["errors_mm"]
        lines.append(
            f"{r['object']:<18} {r['grasp']:<5} {r['seed']:>4} {e['thumb_tip']:6.1f} {e['index_tip']:6.1f} "
            f"{e['wrist']:6.1f} {e['mean21']:6.1f} {e['max21']:6.1f} {r['rotation_error_deg']:5.1f} "
            f"{r['hand_length_m']:6.3f} {r['fit_s']:6.2f} {r['fit_cpu_s']:6.2f}"
        )
    done = [r for r in rows if "skipped" not in r]
    if done:
        lines.append("-" * len(head))

        def mean(key):
            return statistics.mean(r["errors_mm"][key] for r in done)

        lines.append(
            f"{'mean':<29} {mean('thumb_tip'):6.1f} {mean('index_tip'):6.1f} {mean('wrist'):6.1f} "
            f"{mean('mean21'):6.1f} {mean('max21'):6.1f} {'':>5} {'':>6} "
            f"{statistics.median(r['fit_s'] for r in done):6.2f} {statistics.median(r['fit_cpu_s'] for r in done):6.2f}"
        )
        ok = sum(r["within_target"] for r in done)
        lines.append(
            f"errors in mm (thumb tip, index tip, wrist, mean/max of 21 keypoints), rot = hand frame error in deg, "
            f"L = fitted hand length; last row: means, median times. Within {TARGET_MM:.0f} mm (thumb, index, wrist): "
            f"{ok}/{len(done)}; all three within {GOAL_MM:.0f} mm: "
            f"{sum(max(r['errors_mm'][k] for k in ('thumb_tip', 'index_tip', 'wrist')) < GOAL_MM for r in done)}"
            f"/{len(done)}"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="", help="comma-separated names (default: built-ins + a few YCB)")
    parser.add_argument("--grasps", default="side,top", help="comma-separated grasp kinds (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first demonstration (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=60, help="frames per demonstration (default: %(default)s)")
    parser.add_argument("--image-scale", type=float, default=0.5, help="of 640x480 (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=Path("out/hand_fit_bench.json"), help="where to write JSON")
    parser.add_argument("--keep", type=Path, help="record the demonstrations here (default: a temporary folder)")
    args = parser.parse_args()

    from demograsp.errors import DemoGraspError
    from teacher.hand_fit import HandFitConfig

    names, dirs = _objects([n for n in args.objects.split(",") if n])
    grasps = [g for g in args.grasps.split(",") if g]
    config = HandFitConfig()
    machine = machine_info()
    rows = []
    with tempfile.TemporaryDirectory(prefix="hand_fit_bench_") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        index = 0
        for name in names:
            for grasp in grasps:
                seed = args.seed + index
                index += 1
                try:
                    row = run_one(work, name, grasp, seed, args, dirs, config)
                except DemoGraspError as exc:  # e.g. no grasp of this kind holds this object
                    row = {"object": name, "grasp": grasp, "seed": seed, "skipped": f"{type(exc).__name__}: {exc}"}
                rows.append(row)
                e = row.get("errors_mm")
                status = row.get("skipped") or (
                    f"thumb {e['thumb_tip']:.1f} index {e['index_tip']:.1f} wrist {e['wrist']:.1f} "
                    f"mean21 {e['mean21']:.1f} mm, fit {row['fit_s']:.2f} s"
                )
                print(f"{name} {grasp} seed {seed}: {status}", flush=True)
    table = format_table(rows)
    print(
        f"\nmachine: {machine['cpus']} CPUs ({machine['cpu']}), {machine['platform']}, Python {machine['python']}, "
        f"torch {machine['torch']}, load average at start {machine['load_average_at_start']}"
    )
    print(
        f"demonstrations: {args.frames} frames at image scale {args.image_scale}, "
        f"seeds {args.seed}..{args.seed + len(rows) - 1}"
    )
    print(table)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(
        json.dumps(
            {
                "benchmark": "hand_fit",
                "machine": machine,
                "target_mm": TARGET_MM,
                "goal_mm": GOAL_MM,
                "frames": args.frames,
                "image_scale": args.image_scale,
                "seeds": [r["seed"] for r in rows],
                "config": config.model_dump(mode="json"),
                "results": rows,
            },
            indent=2,
        )
    )
    args.json.with_suffix(".txt").write_text(table + "\n")
    print(f"wrote {args.json} and {args.json.with_suffix('.txt')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
