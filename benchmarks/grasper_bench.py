"""Grasper benchmark: pose accuracy and identity on simulated scenes, and frame-to-grasp latency.

Usage:
  python benchmarks/grasper_bench.py --library LIB [--alignment LIB/alignment.json]   # taught records
  python benchmarks/grasper_bench.py --teach [--objects a,b] [--frames 300]           # record + teach first
  python benchmarks/grasper_bench.py --dev-true-mesh                                  # development only

Records: headline figures need records TAUGHT from simulated demonstrations (``--library``
made by ``demograsp teach``, or ``--teach``: ``demograsp sim record-demo`` then ``demograsp
teach`` as subprocesses, seeds ``--seed + k``). ``--dev-true-mesh`` builds records from the
objects' TRUE meshes instead (tests/grasper/truemesh.py): every figure it prints is labelled
a development figure and must never be reported as a result.

1. Accuracy. Scenes are built by the simulator with seeds ``--seed0 + i``: every library
   object alone (``--singles`` seeds each, table areas cycled) and ``--multi`` scenes of 4
   library objects at random positions and yaws. The grasper sees only the head-camera
   frame. A case succeeds when the object's best entry has the right name and ADD-S below
   10% of the object's diameter (ADD-S: mean over the record's points posed by the estimate
   of the distance to the closest point of the record posed by the truth; a taught record's
   frame is tied to the true object by its demonstration's ground truth, ``alignment.json``;
   the diameter is the true mesh's, not the record's).
   A wrong identity is an entry whose name is not the object at its place. Scenes of objects
   outside a half library must give empty lists (each half against the other's scenes).
2. Latency. Libraries of 1, 10 and 100 records (the 100 are the records plus scaled copies,
   renamed), each planning ``--latency-frames`` single-object frames of the objects in that
   library, taken in turn from each (one of every object's scenes before a second of any;
   earlier runs took the first frames in name order, which at 10 records were only the
   banana's, cracker box's and foam brick's): wall time of
   ``plan()`` p50/p95 cold (IK cache emptied per frame, every frame a new scene) and warm
   (the same frame again: IK verdicts cached), the perception part alone (no IK), CPU time
   per frame, model-loading time and the process's peak memory.

Prints tables and writes the JSON beside them (``--json``), with seeds, sizes, machine and load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # as `demograsp grasper serve` runs (grasper/cli.py)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SIZES = (1, 10, 100)
VARIANT_SCALES = (0.55, 0.65, 0.75, 1.35, 1.5, 1.65, 1.8, 2.0, 2.25)


def _cli(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "demograsp.cli", *map(str, args)], capture_output=True, text=True, env=env
    )


# Libraries ------------------------------------------------------------------------------


def teach_library(objects, root: Path, frames: int, seed: int, object_dir) -> tuple[Path, dict]:
    """Record a demonstration of each object and teach it; returns the library and the record-to-truth alignment."""
    from demograsp.demo_folder import read_demo_folder
    from library.store import Library

    root.mkdir(parents=True, exist_ok=True)
    lib, alignment, not_taught = root / "library", {}, {}
    for k, name in enumerate(objects):
        demo = root / "demos" / f"{name}_s{seed + k}"
        extra = ["--object-dir", object_dir] if name.startswith("Ycb") and object_dir else []
        if not (demo / "intrinsic.json").is_file():
            out = _cli(
                "sim",
                "record-demo",
                "--object",
                name,
                "--frames",
                frames,
                "--seed",
                seed + k,
                "--out",
                demo,
                "--overwrite",
                "--quiet",
                *extra,
            )
            if out.returncode:
                raise SystemExit(f"record-demo {name} failed: {out.stderr.strip()[-400:]}")
        out = _cli("teach", demo, "--name", name, "--library", lib, "--quiet", "--json")
        if out.returncode:  # the teacher refused the demonstration: that object is not in the library
            why = (out.stderr.strip().splitlines() or ["no output"])[-1]
            not_taught[name] = why
            print(f"not taught: {name}: {why}", file=sys.stderr, flush=True)
            continue
        with Library(lib, create=False) as library:
            record = library.get(name)
        _, gt = read_demo_folder(demo).gt()
        first = int(record.provenance.get("model_frame_index", 0))
        T_object_record = np.linalg.inv(gt["T_camera_object"][first]) @ record.T_camera0_object
        alignment[name] = T_object_record.reshape(-1).tolist()
    if not alignment:
        raise SystemExit("the teacher learned none of the objects: no taught library, no figure")
    (lib / "alignment.json").write_text(json.dumps(alignment))
    (lib / "not_taught.json").write_text(json.dumps(not_taught))
    return lib, alignment


def true_mesh_library(objects, root: Path, object_dir) -> Path:
    """DEVELOPMENT ONLY: records from the objects' true meshes (never a headline figure)."""
    from library.store import Library
    from tests.grasper.truemesh import true_mesh_record

    lib = root / "library_true_mesh"
    if (lib / "alignment.json").is_file():
        return lib
    with Library(lib) as library:
        for i, name in enumerate(objects):
            library.add(true_mesh_record(name, [object_dir] if object_dir else [], seed=i), message="true mesh (dev)")
    (lib / "alignment.json").write_text(json.dumps({n: np.eye(4).reshape(-1).tolist() for n in objects}))
    return lib


def scaled_copy(record, name: str, scale: float):
    """A renamed copy of a record at ``scale`` (a distractor for the latency runs)."""
    from library.record import Geometry, Grasp, Record

    g = record.geometry
    grasps = []
    for grasp in record.grasps:
        T = grasp.T_object_palm.copy()
        T[:3, 3] *= scale
        grasps.append(Grasp(T, min(1.0, grasp.opening_m * scale), grasp.kind, grasp.hand, grasp.demo_digest))
    geometry = Geometry(
        g.vertices_m * scale, g.faces, g.points_m * scale, g.normals, symmetry=g.symmetry, colors=g.colors
    )
    return Record(name, geometry, tuple(grasps), record.thumbnail_png, notes=f"{record.name} x{scale} (bench copy)")


# Scenes ----------------------------------------------------------------------------------


def render_scenes(objects, singles: int, multi: int, seed0: int, object_dir) -> list[dict]:
    """Seeded scenes of the simulator: frame bytes and truth (the benchmark may read the sim; the grasper never)."""
    from sim.world.scene import trial_area
    from sim.world.world import SimWorld, WorldConfig

    scenes = []
    rng = np.random.default_rng(seed0)
    with SimWorld(
        WorldConfig(objects=list(objects), object_dirs=[object_dir] if object_dir else [], seed=seed0)
    ) as world:
        plan = [([n], seed0 + i, trial_area(i, world.sim.table)) for n in objects for i in range(singles)]
        plan += [
            (list(rng.choice(objects, min(4, len(objects)), replace=False)), seed0 + 1000 + i, None)
            for i in range(multi)
        ]
        for names, seed, area in plan:
            try:
                world.reset(seed=seed, area=area, objects=names)
            except Exception as exc:  # a scene that cannot be placed is skipped, and said so  # noqa: BLE001
                print(f"  scene {names} seed {seed} skipped: {exc}", file=sys.stderr)
                continue
            T_base_world = np.linalg.inv(world.T_world_base)
            truth = {o.name: T_base_world @ world.scene.pose(o.name) for o in world.scene.objects}
            scenes.append(
                {
                    "kind": "single" if len(names) == 1 else "multi",
                    "seed": seed,
                    "area": area,
                    "frame": world.capture().to_bytes(),
                    "truth": truth,
                }
            )
    return scenes


# Accuracy --------------------------------------------------------------------------------


def true_diameters(names, object_dir) -> dict[str, float]:
    """Each object's diameter (m) from its true mesh (the benchmark may read the sim's objects)."""
    from grasper.metrics import diameter
    from sim.world.objects import object_mesh, resolve_object

    dirs = [object_dir] if object_dir else []
    return {n: diameter(np.asarray(object_mesh(resolve_object(n, dirs)).vertices)) for n in names}


def accuracy(planner, scenes, records, alignment, diam: dict[str, float]) -> dict:
    """ADD-S of each case against 10% of ``diam``: the TRUE object's diameter (a record's own
    would grow with any stray surface it holds, and loosen its threshold).
    """
    from demograsp.protocol import SceneFrame
    from grasper.metrics import add_s
    from grasper.transforms import transform

    points = {n: np.asarray(r.geometry.points_m, dtype=float) for n, r in records.items()}
    align = {n: np.asarray(alignment[n], dtype=float).reshape(4, 4) for n in records}
    rows, wrong, entries = [], 0, 0
    for scene in scenes:
        result = planner.plan(SceneFrame.from_bytes(scene["frame"]))
        best = {}
        for o in result.objects:
            best.setdefault(o.name, o)
        entries += len(best)
        truth = scene["truth"]
        centres = {
            n: transform(T @ align[n], points[n].mean(axis=0, keepdims=True))[0]
            for n, T in truth.items()
            if n in records
        }
        for name, o in best.items():
            # which true object stands where the entry puts its object (nearest centre)
            here = transform(o.T_base_object, points[name].mean(axis=0, keepdims=True))[0]
            if min(centres, key=lambda n: np.linalg.norm(centres[n] - here)) != name:
                wrong += 1
        for name, T_true in truth.items():
            if name not in records:
                continue
            o = best.get(name)
            error = None if o is None else add_s(points[name], o.T_base_object, T_true @ align[name])
            rows.append(
                {
                    "kind": scene["kind"],
                    "seed": scene["seed"],
                    "object": name,
                    "found": o is not None,
                    "add_s_mm": None if error is None else 1000 * error,
                    "diameter_mm": 1000 * diam[name],
                    "success": error is not None and error < 0.1 * diam[name],
                    "time_s": result.processing_time_s,
                }
            )
    out = {"rows": rows, "wrong_identities": wrong, "entries": entries}
    for kind in ("single", "multi"):
        mine = [r for r in rows if r["kind"] == kind]
        if mine:
            out[kind] = {
                "cases": len(mine),
                "successes": sum(r["success"] for r in mine),
                "rate_pct": 100.0 * sum(r["success"] for r in mine) / len(mine),
                "missed": sum(not r["found"] for r in mine),
            }
    out["wrong_identity_pct"] = 100.0 * wrong / max(1, entries)
    return out


def empty_scenes(records, scenes, config) -> dict:
    """Each half of the library against the single-object scenes of the other half: nothing found.

    Returns the totals and, per half, the library, the scenes, and what was found where
    nothing should have been (``{"object", "seed", "found"}``).
    """
    from demograsp.protocol import SceneFrame
    from grasper.planner import GraspPlanner

    names = sorted(records)
    halves = []
    for kept in (names[::2], names[1::2]):
        if not kept:
            continue
        planner = GraspPlanner([records[n] for n in kept], config)
        others = [s for s in scenes if s["kind"] == "single" and not set(s["truth"]) & set(kept)]
        wrong = []
        for s in others:
            found = sorted({o.name for o in planner.plan(SceneFrame.from_bytes(s["frame"])).objects})
            if found:
                wrong.append({"object": next(iter(s["truth"])), "seed": s["seed"], "found": found})
        halves.append({"library": kept, "scenes": len(others), "scenes_with_entries": len(wrong), "entries": wrong})
    return {
        "scenes": sum(h["scenes"] for h in halves),
        "scenes_with_entries": sum(h["scenes_with_entries"] for h in halves),
        "halves": halves,
    }


# Latency ---------------------------------------------------------------------------------


def latency(records, scenes, config, frames: int) -> list[dict]:
    from demograsp.config import merge
    from demograsp.protocol import SceneFrame
    from grasper.choose import IKCache
    from grasper.config import GrasperConfig
    from grasper.planner import GraspPlanner

    base = list(records.values())
    pool = base + [scaled_copy(r, f"{r.name}_x{s:g}".replace(".", "p"), s) for s in VARIANT_SCALES for r in base]
    singles = [s for s in scenes if s["kind"] == "single"]
    no_ik = GrasperConfig.model_validate(merge(config.model_dump(), {"choose": {"ik_checks": 0}}))
    rows = []
    for size in SIZES:
        library = pool[:size] if size <= len(pool) else pool
        names = {r.name for r in library}
        frames_here = _in_turn([s for s in singles if set(s["truth"]) <= names], frames) or singles[:frames]
        t0 = time.perf_counter()
        planner = GraspPlanner(library, config)
        load_s = time.perf_counter() - t0
        perception = GraspPlanner(library, no_ik, cache=planner.cache)
        cold, warm, cpu, bare = [], [], [], []
        for scene in frames_here:
            frame = SceneFrame.from_bytes(scene["frame"])
            planner.chooser.cache = IKCache(config.choose.ik_cache)  # cold: nothing known about this scene
            c0, w0 = time.process_time(), time.perf_counter()
            planner.plan(frame)
            cold.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
            w0 = time.perf_counter()
            planner.plan(frame)  # the same scene again: a camera stream of a still table
            warm.append(time.perf_counter() - w0)
            w0 = time.perf_counter()
            perception.plan(frame)
            bare.append(time.perf_counter() - w0)
        rows.append(
            {
                "library_size": len(library),
                "frames": len(frames_here),
                "frame_objects": sorted({next(iter(s["truth"])) for s in frames_here}),
                "model_load_s": load_s,
                "cold_p50_ms": 1000 * float(np.percentile(cold, 50)),
                "cold_p95_ms": 1000 * float(np.percentile(cold, 95)),
                "warm_p50_ms": 1000 * float(np.percentile(warm, 50)),
                "warm_p95_ms": 1000 * float(np.percentile(warm, 95)),
                "perception_p50_ms": 1000 * float(np.percentile(bare, 50)),
                "perception_p95_ms": 1000 * float(np.percentile(bare, 95)),
                "cpu_per_frame_ms": 1000 * float(np.mean(cpu)),
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            }
        )
        print(_latency_line(rows[-1]), flush=True)
    return rows


def _in_turn(scenes: list[dict], count: int) -> list[dict]:
    """Up to ``count`` single-object scenes taken in turn from each object (its seeds in order)."""
    by_object: dict[str, list[dict]] = {}
    for s in scenes:
        by_object.setdefault(next(iter(s["truth"])), []).append(s)
    rounds = max((len(v) for v in by_object.values()), default=0)
    ordered = [v[i] for i in range(rounds) for v in by_object.values() if i < len(v)]
    return ordered[:count]


def _latency_line(r: dict) -> str:
    return (
        f"{r['library_size']:>4} records  cold p50/p95 {r['cold_p50_ms']:6.0f}/{r['cold_p95_ms']:6.0f} ms  "
        f"warm {r['warm_p50_ms']:6.0f}/{r['warm_p95_ms']:6.0f} ms  perception {r['perception_p50_ms']:5.0f}/"
        f"{r['perception_p95_ms']:5.0f} ms  cpu {r['cpu_per_frame_ms']:6.0f} ms/frame  load "
        f"{r['model_load_s']:5.1f} s  peak {r['peak_rss_mb']:5.0f} MB"
    )


# Grasp trials -----------------------------------------------------------------------------


class GrasperSource:
    """The grasper as a grasp source of the sim's trial harness: it sees the head-camera frame only."""

    name = "grasper"
    reads_ground_truth = False
    needs_frame = True

    def __init__(self, planner):
        self.planner = planner

    def propose(self, frame, target: str):
        from sim.evaluation.sources import Proposal

        result = self.planner.plan(frame, target)
        return [Proposal(o.T_base_palm, o.opening_m, o.grasp_source) for o in result.objects if o.name == target]


def grasp_trials(planner, objects, trials: int, seed0: int, object_dir) -> dict:
    """The paper's protocol with the grasper's candidates: trial i of an object with seed seed0 + i in area i % 3."""
    from sim.evaluation.harness import run_trial, summarize
    from sim.world.scene import trial_area
    from sim.world.world import SimWorld, WorldConfig

    results = []
    source = GrasperSource(planner)
    with SimWorld(
        WorldConfig(objects=list(objects), object_dirs=[object_dir] if object_dir else [], seed=seed0)
    ) as world:
        for name in objects:
            for i in range(trials):
                try:
                    results.append(run_trial(world, source, name, seed0 + i, trial_area(i, world.sim.table), [name]))
                except Exception as exc:  # no candidate (nothing found) is a failed trial  # noqa: BLE001
                    print(f"  trial {name} seed {seed0 + i}: {type(exc).__name__}: {exc}", file=sys.stderr)
                    from sim.evaluation.harness import TrialResult

                    results.append(TrialResult(name, [name], seed0 + i, i % 3, False, "no_candidate", 0))
                r = results[-1]
                print(f"  trial {name} seed {r.seed}: {r.reason} after {r.planning_attempts} attempt(s)", flush=True)
    return {"rows": summarize(results), "trials": [r.to_dict() for r in results]}


# Main ------------------------------------------------------------------------------------


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--library", type=Path, help="library of TAUGHT records (its alignment.json ties each to truth)"
    )
    parser.add_argument("--alignment", type=Path, help="record-to-object alignment (default: LIB/alignment.json)")
    parser.add_argument("--teach", action="store_true", help="record demonstrations and teach them first")
    parser.add_argument("--dev-true-mesh", action="store_true", help="DEVELOPMENT: records from true meshes")
    parser.add_argument("--objects", default=None, help="objects (default: the built-ins and the shared YCB set)")
    parser.add_argument("--frames", type=int, default=300, help="frames per taught demonstration")
    parser.add_argument("--seed", type=int, default=0, help="first demonstration seed")
    parser.add_argument("--seed0", type=int, default=100, help="first scene seed")
    parser.add_argument("--singles", type=int, default=5, help="single-object scenes per object")
    parser.add_argument("--multi", type=int, default=20, help="scenes of 4 objects")
    parser.add_argument("--latency-frames", type=int, default=24, help="frames planned per library size")
    parser.add_argument(
        "--execute",
        type=int,
        default=0,
        metavar="N",
        help="also run N grasp trials per object in the sim with the grasper's candidates",
    )
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "grasper_bench")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "grasper_bench.json")
    args = parser.parse_args()

    from demograsp.paths import ycb_dir
    from grasper.config import GrasperConfig
    from library.store import Library

    ycb = ycb_dir()
    objects = (
        [o.strip() for o in args.objects.split(",") if o.strip()]
        if args.objects
        else ["block", "duck", "lego", "mug"]
        + (sorted(p.name for p in ycb.iterdir() if (p / "model.urdf").is_file()) if ycb else [])
    )
    load_start = os.getloadavg()
    if args.library:
        lib, source = args.library, "taught (given library)"
        alignment = json.loads((args.alignment or lib / "alignment.json").read_text())
    elif args.teach:
        lib, alignment = teach_library(objects, args.work, args.frames, args.seed, ycb)
        source = "taught from simulated demonstrations (demograsp sim record-demo + demograsp teach)"
    elif args.dev_true_mesh:
        lib = true_mesh_library(objects, args.work, ycb)
        alignment = json.loads((lib / "alignment.json").read_text())
        source = "TRUE MESHES: development figures only, never a headline figure"
    else:
        parser.error("give --library LIB (taught), --teach, or --dev-true-mesh (development only)")
    with Library(lib, create=False) as library:
        view = library.checkout(library.head_number())
        records = {n: view.record(n) for n in view.names() if n in objects}
    config = GrasperConfig()
    print(f"records: {source}; {len(records)} objects; scenes seed0 {args.seed0}", flush=True)
    t0 = time.perf_counter()
    scenes = render_scenes(sorted(records), args.singles, args.multi, args.seed0, ycb)
    print(f"rendered {len(scenes)} scenes in {time.perf_counter() - t0:.0f} s", flush=True)

    from grasper.planner import GraspPlanner

    planner = GraspPlanner(list(records.values()), config)
    acc = accuracy(planner, scenes, records, alignment, true_diameters(sorted(records), ycb))
    empty = empty_scenes(records, scenes, config)
    for kind in ("single", "multi"):
        if kind in acc:
            a = acc[kind]
            print(
                f"{kind:>6}: ADD-S < 10% diameter {a['successes']}/{a['cases']} ({a['rate_pct']:.1f}%), "
                f"{a['missed']} not found",
                flush=True,
            )
    print(
        f"wrong identities: {acc['wrong_identities']}/{acc['entries']} ({acc['wrong_identity_pct']:.1f}%); "
        f"scenes without a taught object: {empty['scenes_with_entries']}/{empty['scenes']} gave entries",
        flush=True,
    )
    for half in empty["halves"]:
        for e in half["entries"]:
            print(f"  {e['object']} seed {e['seed']} taken for {', '.join(e['found'])}", flush=True)
    lat = latency(records, scenes, config, args.latency_frames)
    trials = None
    if args.execute:
        trials = grasp_trials(planner, sorted(records), args.execute, args.seed0 + 5000, ycb)
        from sim.evaluation.harness import format_table

        print(format_table(trials["rows"]), flush=True)
    report = {
        "benchmark": "grasper",
        "records": source,
        "headline": not args.dev_true_mesh,
        "objects": sorted(records),
        "seeds": {"scenes_seed0": args.seed0, "demo_seed0": args.seed},
        "singles_per_object": args.singles,
        "multi_scenes": args.multi,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_start": load_start,
            "loadavg_end": os.getloadavg(),
        },
        "config": config.model_dump(mode="json"),
        "accuracy": {k: v for k, v in acc.items() if k != "rows"},
        "cases": acc["rows"],
        "empty_scenes": empty,
        "latency": lat,
        "not_taught": json.loads((lib / "not_taught.json").read_text()) if (lib / "not_taught.json").is_file() else {},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
