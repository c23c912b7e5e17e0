"""Shape-completion benchmark: taught records before and after completion, against the true shapes.

Usage: python benchmarks/completion_bench.py [--objects a,b] [--fractions 1.0,0.5,0.3]
       [--frames 300] [--seed 2000] [--workers 2] [--json out/completion_bench.json] [--keep DIR]

For every evaluation object x fraction: ``demograsp sim record-demo`` records a side-grasp
demonstration (the demonstrator's varied hands and looks) keeping that share of the turn,
then the teacher runs on it in a child process with completion on (``Teacher.run``: it reads
only color/, depth/, intrinsic.json and meta.json; segmenter masks). The child compares, in
the demonstration's model frame (allowed here, in a benchmark), with the true mesh placed by
gt/:

- before = the fused object surface the teacher observed (what ``--no-completion`` stores);
  after = the record the teacher stored (the fused surface plus the completed one);
- volumetric IoU on the completion's own 32^3 grid (the network's grid, placed by the
  teacher around the observed surface): truth = the voxels the true solid fills or its
  surface touches (what the network is trained to predict); before = the voxels the fused
  surface touches, with the space they enclose filled; after = the same for the record's
  surface, united with the merged completed occupancy. Also on 32^3 and 64^3 grids around
  the true shape, the completed occupancy read there at the nearest voxel: a coarser grid
  resampled into a finer one, its boundary voxels overhang (about one voxel of false
  positives all round), so even a perfect completion scores below 1 there: ``iou_ceiling``
  and ``iou64_ceiling`` are the true occupancy on the completion's grid read the same way;
- Chamfer distance both ways, mean of nearest distances: record -> truth (accuracy) and
  truth -> record (completeness), on 20,000 points sampled on the true surface;
- completion's confidence and time.

Evaluation objects only: the network is trained on training shapes (teacher/data/split.json).
Prints a table and writes a JSON beside it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_OBJECTS = "mug,duck,YcbMustardBottle,YcbPowerDrill,YcbCrackerBox,YcbTomatoSoupCan"


def _solid(points: np.ndarray, box) -> np.ndarray:
    """Voxels the points touch, with the space they enclose filled."""
    from scipy.ndimage import binary_fill_holes

    grid = np.zeros((box.size,) * 3, bool)
    idx, inside = box.cells(points)
    if inside.any():
        i, j, k = idx[inside].T
        grid[i, j, k] = True
    return binary_fill_holes(grid)


def _resample(field: np.ndarray, field_box, box) -> np.ndarray:
    """A grid (on ``field_box``) read at the voxel centres of ``box`` (nearest voxel)."""
    idx, inside = field_box.cells(box.centres())
    out = np.zeros(len(idx), bool)
    i, j, k = idx[inside].T
    out[inside] = field[i, j, k]
    return out.reshape((box.size,) * 3)


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return float("nan")
    return float(np.mean(cKDTree(b).query(a)[0]))


def _measure(demo: str, name: str, object_dirs: list[str], queue) -> None:
    """Child process: teach with completion, compare before and after with the true shape."""
    import trimesh

    from demograsp.demo_folder import read_demo_folder
    from demograsp.volume_grid import grid_around, mesh_occupancy
    from sim.world.objects import object_mesh, resolve_object
    from teacher.completion_training import grid_iou
    from teacher.config import TeacherConfig
    from teacher.pipeline import Teacher

    try:
        t0 = time.perf_counter()
        result = Teacher(TeacherConfig()).run(Path(demo), name)
        wall = time.perf_counter() - t0
        _, gt = read_demo_folder(Path(demo)).gt()
        first = result.fusion.track.first
        mesh = object_mesh(resolve_object(name, [Path(d) for d in object_dirs]))
        T = np.asarray(gt["T_camera_object"][first])
        truth_v = np.asarray(mesh.vertices) @ T[:3, :3].T + T[:3, 3]  # model frame = camera frame `first`
        truth_mesh = trimesh.Trimesh(truth_v, mesh.faces, process=False)
        truth_points, _ = trimesh.sample.sample_surface(truth_mesh, 20000, seed=0)
        T_mo = result.T_model_object
        observed = result.observed_points
        g = result.record.geometry
        record_points = np.concatenate(
            [g.points_m @ T_mo[:3, :3].T + T_mo[:3, 3], g.vertices_m @ T_mo[:3, :3].T + T_mo[:3, 3]]
        )
        c = result.completion
        iou, ceiling = {}, {}
        for size in (32, 64):
            box = grid_around(truth_v, size, pad_fraction=0.1, pad_m=0.01)
            truth = mesh_occupancy(truth_v, mesh.faces, box)
            before = _solid(observed, box)
            after = _solid(record_points, box)
            if c is not None:
                after |= _resample(c.solid(), c.box, box)
                # a perfect completion (the true occupancy on the completion's grid) read the same way
                perfect = _resample(mesh_occupancy(truth_v, mesh.faces, c.box), c.box, box)
                ceiling[size] = grid_iou(perfect, truth)
            iou[size] = (grid_iou(before, truth), grid_iou(after, truth))
        if c is not None:  # on the completion's own grid: no resampling of one voxel grid into another
            truth = mesh_occupancy(truth_v, mesh.faces, c.box)
            before, after = _solid(observed, c.box), _solid(record_points, c.box) | c.solid()
            iou["own"] = (grid_iou(before, truth), grid_iou(after, truth))
        else:
            iou["own"] = (float("nan"), float("nan"))
        np.savez_compressed(  # what the figures are computed from, to look at or measure again
            Path(demo) / "completion_bench.npz",
            observed_model=observed,
            record_points_model=record_points,
            truth_vertices_model=truth_v,
            truth_faces=np.asarray(mesh.faces),
            field=c.field if c is not None else np.zeros(0),
            field_box=json.dumps(c.box.to_dict()) if c is not None else "",
        )
        queue.put(
            {
                "ok": True,
                "frames_used": result.frames_used,
                "iou_before": iou[32][0],
                "iou_after": iou[32][1],
                "iou64_before": iou[64][0],
                "iou64_after": iou[64][1],
                "iou_ceiling": ceiling.get(32, float("nan")),
                "iou64_ceiling": ceiling.get(64, float("nan")),
                "iou_own_before": iou["own"][0],
                "iou_own_after": iou["own"][1],
                "accuracy_before_mm": 1000 * _chamfer(observed, truth_points),
                "accuracy_after_mm": 1000 * _chamfer(record_points, truth_points),
                "completeness_before_mm": 1000 * _chamfer(truth_points, observed),
                "completeness_after_mm": 1000 * _chamfer(truth_points, record_points),
                "confidence": None if c is None else c.confidence,
                "added_points": 0 if c is None else len(c.added_points),
                "complete_s": result.timings_s.get("complete"),
                "wall_s": wall,
            }
        )
    except Exception as exc:  # a failed teach is a result of the benchmark, not its crash
        queue.put({"ok": False, "error": f"{type(exc).__name__}: {exc}"})


def _run_one(job: dict) -> dict:
    from benchmarks.teach_bench import _record

    demo = Path(job["keep"]) / f"{job['object']}_f{job['fraction']}"
    object_dir = Path(job["object_dir"]) if job["object_dir"] else None
    why = _record(job["object"], "side", job["frames"], job["fraction"], job["seed"], demo, object_dir)
    row = {"object": job["object"], "fraction": job["fraction"], "seed": job["seed"]}
    if why is not None:
        return {**row, "ok": False, "error": f"record-demo: {why}"}
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_measure, args=(str(demo), job["object"], job["object_dirs"], queue))
    proc.start()
    out = queue.get()
    proc.join()
    return {**row, **out}


def _summary(rows: list[dict], fractions: list[float]) -> dict:
    out = {}
    for f in fractions:
        ok = [r for r in rows if r["fraction"] == f and r.get("ok")]
        if not ok:
            continue
        out[str(f)] = {
            "objects": len(ok),
            **{
                k: round(float(np.median([r[k] for r in ok])), 4 if "iou" in k else 2)
                for k in (
                    "iou_before",
                    "iou_after",
                    "iou64_before",
                    "iou64_after",
                    "iou_ceiling",
                    "iou64_ceiling",
                    "iou_own_before",
                    "iou_own_after",
                    "accuracy_before_mm",
                    "accuracy_after_mm",
                    "completeness_before_mm",
                    "completeness_after_mm",
                )
            },
            "completeness_improved": sum(r["completeness_after_mm"] < r["completeness_before_mm"] for r in ok),
            "iou_improved": sum(r["iou_own_after"] > r["iou_own_before"] for r in ok),
        }
    return out


def main() -> int:
    from demograsp.paths import ycb_dir

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=DEFAULT_OBJECTS)
    parser.add_argument("--fractions", default="1.0,0.5,0.3")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seed", type=int, default=2000, help="demonstration seed of the first object")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "completion_bench.json")
    parser.add_argument("--keep", type=Path, default=ROOT / "out" / "completion_bench" / "demos")
    args = parser.parse_args()
    objects = [o for o in args.objects.split(",") if o]
    fractions = [float(f) for f in args.fractions.split(",") if f]
    ycb = ycb_dir()
    if any(o.startswith("Ycb") for o in objects) and ycb is None:
        print("completion_bench: ../shared/objects/ycb not found; pass built-in objects with --objects")
        return 2
    args.keep.mkdir(parents=True, exist_ok=True)
    jobs = [
        {
            "object": o,
            "fraction": f,
            "seed": args.seed + k,
            "frames": args.frames,
            "keep": str(args.keep),
            "object_dir": str(ycb) if o.startswith("Ycb") else None,
            "object_dirs": [str(ycb)] if ycb else [],
        }
        for k, o in enumerate(objects)
        for f in fractions
    ]
    started = time.perf_counter()
    from concurrent.futures import ThreadPoolExecutor, as_completed

    # threads: each job's work runs in its own processes (record-demo, the teaching child)
    with ThreadPoolExecutor(args.workers) as pool:
        rows = []
        for row in (f.result() for f in as_completed([pool.submit(_run_one, job) for job in jobs])):
            rows.append(row)
            if row.get("ok"):
                print(
                    f"{row['object']:<18} f={row['fraction']:<4} "
                    f"IoU {row['iou_own_before']:.3f} -> {row['iou_own_after']:.3f} "
                    f"(truth grid {row['iou_before']:.3f} -> {row['iou_after']:.3f})  "
                    f"accuracy {row['accuracy_before_mm']:5.1f} -> {row['accuracy_after_mm']:5.1f} mm  "
                    f"completeness {row['completeness_before_mm']:5.1f} -> {row['completeness_after_mm']:5.1f} mm  "
                    f"conf {row['confidence']:.2f}  complete {row['complete_s']:.2f} s",
                    flush=True,
                )
            else:
                print(f"{row['object']:<18} f={row['fraction']:<4} failed: {row.get('error')}", flush=True)
    rows.sort(key=lambda r: (objects.index(r["object"]), -r["fraction"]))
    summary = _summary(rows, fractions)
    print("\nmedians over objects (before -> after completion)")
    print(
        "fraction  objects  IoU own grid   IoU truth grid  accuracy mm    completeness mm  improved (completeness, IoU)"
    )
    for f, s in summary.items():
        print(
            f"{f:<9} {s['objects']:<8} {s['iou_own_before']:.3f} -> {s['iou_own_after']:.3f}  "
            f"{s['iou_before']:.3f} -> {s['iou_after']:.3f} (perfect {s['iou_ceiling']:.2f})  "
            f"{s['accuracy_before_mm']:5.1f} -> {s['accuracy_after_mm']:5.1f}  "
            f"{s['completeness_before_mm']:5.1f} -> {s['completeness_after_mm']:5.1f}     "
            f"{s['completeness_improved']}/{s['objects']}, {s['iou_improved']}/{s['objects']}"
        )
    report = {
        "benchmark": "completion_bench",
        "command": "python benchmarks/completion_bench.py " + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": mp.cpu_count()},
        "seconds": round(time.perf_counter() - started, 1),
        "summary": summary,
        "rows": rows,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
