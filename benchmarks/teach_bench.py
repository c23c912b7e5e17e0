"""Teacher benchmark: simulated demonstrations of evaluation objects, taught, measured against ground truth.

Usage: python benchmarks/teach_bench.py [--objects a,b] [--grasps side,top] [--frames 300]
       [--fraction 1.0] [--seed 0] [--masks] [--json out/teach_bench.json] [--keep DIR]

For every object x grasp kind: ``demograsp sim record-demo`` records a demonstration (the
demonstrator's varied hands and looks, seed ``seed + k``), then the teacher runs on it in a
child process (``Teacher.run``: reads only color/, depth/, intrinsic.json, meta.json) and the
child compares the result with gt/ (allowed here, in a benchmark):

- segmentation IoU per class (hand, object) against gt/mask, over every frame;
- tracking error: each fused frame's pose against gt (translation at the object's centre,
  rotation angle), RMS and max;
- keypoint error: fitted keypoints against gt keypoints in the model frame (thumb tip,
  index tip, wrist, mean of 21), mm;
- grasp error: the HSR mapping of the fitted hand against the same mapping of the gt
  keypoints (grasp point distance, approach angle);
- time per stage and the child's peak memory (max RSS).

Evaluation objects only (the built-ins and ../shared/objects/ycb): the segmenter is never
trained on them (teacher/data/split.json). Prints a table and writes a JSON beside it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_OBJECTS = "mug,duck,YcbMustardBottle,YcbPowerDrill,YcbTomatoSoupCan,YcbGelatinBox,YcbCrackerBox"


def _record(
    obj: str, grasp: str, frames: int, fraction: float, seed: int, out: Path, object_dir: Path | None
) -> str | None:
    """Record the demonstration (or reuse it); the demonstrator's reason when it cannot be done."""
    cmd = [
        sys.executable,
        "-m",
        "demograsp.cli",
        "sim",
        "record-demo",
        "--object",
        obj,
        "--grasp",
        grasp,
        "--frames",
        str(frames),
        "--fraction",
        str(fraction),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--overwrite",
        "--quiet",
        "--json",
    ]
    if object_dir is not None:
        cmd += ["--object-dir", str(object_dir)]
    if (out / "intrinsic.json").is_file() and json.loads((out / "meta.json").read_text()).get("seed") == seed:
        return None  # already recorded with this seed (--keep)
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode == 2:  # the demonstrator cannot hold it so (e.g. a box too big for a top grasp)
        return (done.stderr.strip().splitlines() or ["record-demo refused"])[-1]
    done.check_returncode()
    return None


def _angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (np.trace(R_a[:3, :3].T @ R_b[:3, :3]) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def _measure(demo: str, name: str, use_masks: bool, queue) -> None:
    """Child process: teach, compare with ground truth, report."""
    import resource

    from demograsp.demo_folder import read_demo_folder
    from demograsp.hsr.hand_mapping import hsr_grasp_from_keypoints
    from teacher.config import TeacherConfig
    from teacher.pipeline import Teacher

    try:
        t0 = time.perf_counter()
        result = Teacher(TeacherConfig()).run(Path(demo), name, use_masks=use_masks)
        wall = time.perf_counter() - t0
        folder = read_demo_folder(Path(demo))
        _, gt = folder.gt()
        n = folder.frame_count
        iou = {}
        for value, cls in ((1, "hand"), (2, "object")):
            inter = union = 0
            for i in range(n):
                g = folder.gt_mask(i) == value
                p = result.labels[i] == value
                inter += int((g & p).sum())
                union += int((g | p).sum())
            iou[cls] = inter / union if union else float("nan")
        track = result.fusion.track
        first = track.first
        T_co = gt["T_camera_object"]
        centre = np.r_[result.fusion.object_cloud().point.positions.numpy().mean(axis=0), 1.0]
        te, re = [], []
        for t in np.flatnonzero(track.used):
            G = T_co[t] @ np.linalg.inv(T_co[first])
            P = track.T_camera_model[t]
            te.append(float(np.linalg.norm((P @ centre - G @ centre)[:3])))
            re.append(_angle_deg(P, G))
        kp_gt = gt["keypoints_camera"][first]  # the model frame is camera frame `first`
        kp = result.hand_fit.keypoints_model
        err = np.linalg.norm(kp - kp_gt, axis=1)
        ours = hsr_grasp_from_keypoints(kp)
        truth = hsr_grasp_from_keypoints(kp_gt)
        queue.put(
            {
                "ok": True,
                "frames": n,
                "frames_used": result.frames_used,
                "mask_source": result.mask_source,
                "iou_hand": iou["hand"],
                "iou_object": iou["object"],
                "track_rms_mm": 1000 * float(np.sqrt(np.mean(np.square(te)))),
                "track_max_mm": 1000 * float(np.max(te)),
                "track_rms_deg": float(np.sqrt(np.mean(np.square(re)))),
                "track_max_deg": float(np.max(re)),
                "loop_edges": track.loop_edges,
                "thumb_tip_mm": 1000 * float(err[4]),
                "index_tip_mm": 1000 * float(err[8]),
                "wrist_mm": 1000 * float(err[0]),
                "mean21_mm": 1000 * float(err.mean()),
                "grasp_point_mm": 1000 * float(np.linalg.norm(ours.grasp_point - truth.grasp_point)),
                "approach_deg": float(np.degrees(np.arccos(np.clip(ours.approach @ truth.approach, -1, 1)))),
                "kind": result.grasp.kind,
                "opening_mm": 1000 * result.grasp.opening_m,
                "hand_length_mm": 1000 * result.hand_fit.hand_length_m,
                "timings_s": result.timings_s,
                "wall_s": wall,
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            }
        )
    except Exception as exc:  # a failed teach is a result of the benchmark, not its crash
        queue.put({"ok": False, "error": f"{type(exc).__name__}: {exc}"})


def _teach_in_child(demo: Path, name: str, use_masks: bool) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_measure, args=(str(demo), name, use_masks, queue))
    proc.start()
    out = queue.get()
    proc.join()
    return out


def _gt_truth(demo: Path) -> dict:
    info = json.loads((demo / "gt" / "info.json").read_text())
    return {"gt_grasp": info.get("grasp"), "appearance": info.get("appearance")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=DEFAULT_OBJECTS)
    parser.add_argument("--grasps", default="side,top")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--fraction", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--masks", action="store_true", help="teach from gt masks (mask/), a diagnostic only")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "teach_bench.json")
    parser.add_argument(
        "--keep",
        type=Path,
        default=ROOT / "out" / "teach_bench_demos",
        help="where the demonstrations are recorded (reused when present)",
    )
    args = parser.parse_args()

    from demograsp.paths import ycb_dir

    ycb = ycb_dir()
    rows, skipped = [], []
    k = 0
    for obj in [o.strip() for o in args.objects.split(",") if o.strip()]:
        object_dir = ycb if obj.startswith("Ycb") else None
        if obj.startswith("Ycb") and ycb is None:
            print(f"skipping {obj}: ../shared/objects/ycb is absent", file=sys.stderr)
            continue
        for grasp in [g.strip() for g in args.grasps.split(",") if g.strip()]:
            seed = args.seed + k
            k += 1
            demo = args.keep / f"{obj}_{grasp}_f{args.frames}_x{args.fraction}_s{seed}"
            t0 = time.perf_counter()
            refused = _record(obj, grasp, args.frames, args.fraction, seed, demo, object_dir)
            if refused:
                skipped.append({"object": obj, "grasp": grasp, "why": refused})
                print(f"skipping {obj} {grasp}: {refused}", file=sys.stderr)
                continue
            if args.masks:
                _record_masks(demo)
            recorded = time.perf_counter() - t0
            out = _teach_in_child(demo, obj, args.masks)
            row = {"object": obj, "grasp": grasp, "seed": seed, "record_s": recorded, **_gt_truth(demo), **out}
            rows.append(row)
            _print_row(row)
    summary = _summary(rows)
    report = {
        "benchmark": "teach",
        "frames": args.frames,
        "fraction": args.fraction,
        "seed0": args.seed,
        "masks": "gt (diagnostic)" if args.masks else "segmenter",
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": mp.cpu_count()},
        "rows": rows,
        "skipped": skipped,
        "summary": summary,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2))
    print(json.dumps(summary, indent=2))
    print(f"wrote {args.json}")
    return 0


def _record_masks(demo: Path) -> None:
    """For --masks: copy gt/mask to mask/ (a diagnostic run that isolates segmentation errors)."""
    import shutil

    if not (demo / "mask").is_dir():
        shutil.copytree(demo / "gt" / "mask", demo / "mask")


_COLUMNS = (
    "iou_hand",
    "iou_object",
    "track_rms_mm",
    "track_max_mm",
    "track_rms_deg",
    "track_max_deg",
    "thumb_tip_mm",
    "index_tip_mm",
    "wrist_mm",
    "mean21_mm",
    "grasp_point_mm",
    "approach_deg",
    "wall_s",
    "peak_rss_mb",
)


def _print_row(row: dict) -> None:
    if not row.get("ok"):
        print(f"{row['object']:<18} {row['grasp']:<5} FAILED: {row['error']}", flush=True)
        return
    t = row["timings_s"]
    print(
        f"{row['object']:<18} {row['grasp']:<5} IoU h/o {row['iou_hand']:.3f}/{row['iou_object']:.3f}  "
        f"track {row['track_rms_mm']:.1f}/{row['track_max_mm']:.1f} mm {row['track_rms_deg']:.2f}/"
        f"{row['track_max_deg']:.2f} deg  kp thumb/index/wrist/mean {row['thumb_tip_mm']:.1f}/"
        f"{row['index_tip_mm']:.1f}/{row['wrist_mm']:.1f}/{row['mean21_mm']:.1f} mm  grasp "
        f"{row['grasp_point_mm']:.1f} mm {row['approach_deg']:.1f} deg  kind {row['kind']}  "
        f"{row['wall_s']:.1f} s ({', '.join(f'{k} {v:.1f}' for k, v in t.items())})  "
        f"{row['peak_rss_mb']:.0f} MB",
        flush=True,
    )


def _summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r.get("ok")]
    out = {"taught": len(ok), "failed": len(rows) - len(ok)}
    for c in _COLUMNS:
        values = [r[c] for r in ok if np.isfinite(r[c])]
        if values:
            out[c] = {"median": float(np.median(values)), "max": float(np.max(values)), "min": float(np.min(values))}
    out["kind_matches_demonstration"] = sum(r["kind"] == r["gt_grasp"] for r in ok)
    return out


if __name__ == "__main__":
    sys.exit(main())
