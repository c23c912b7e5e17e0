"""Oracle-grasp benchmark: how well the simulated HSR grasps when the grasp is known exactly.

Usage: python benchmarks/oracle_bench.py [--objects a,b] [--seeds N] [--json out/oracle_bench.json]

For every object (the built-ins and, when ../shared/objects/ycb is present, the YCB
objects) and every seed 0..N-1, a single-object scene is built in table area seed % 3,
oracle grasps are computed from the object's true pose and mesh (no perception), and the
HSR plans and executes them; success is decided by the physics (lifted, held 3 s). This
measures the robot model, planner and physics, i.e. the ceiling any perception-based
grasp can reach here. Prints per object the success rate, mean planning attempts and the
failure reasons, and writes the same as JSON with the seeds, sizes and machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def oracle_trial(spec, seed: int) -> dict:
    """One trial: a fresh world, the object in area ``seed % 3``, the oracle grasps executed."""
    import pybullet as p

    from sim.grasping import execute_grasp
    from sim.hsr import HSR
    from sim.oracle import oracle_grasps
    from sim.scene import build_scene, create_world, trial_area

    client = create_world()
    try:
        scene = build_scene(client, [spec], seed=seed, area=trial_area(seed))
        robot = HSR.load(client)
        candidates = oracle_grasps(scene, spec.name)
        t0 = time.perf_counter()
        result = execute_grasp(scene, robot, spec.name, candidates)
        return {
            "seed": seed, "area": trial_area(seed), "success": result.success, "reason": result.reason,
            "planning_attempts": result.planning_attempts, "candidates": len(candidates), "label": result.label,
            "detail": result.detail, "timings_s": result.timings_s, "wall_s": time.perf_counter() - t0,
        }
    finally:
        p.disconnect(client)


def oracle_benchmark(specs, seeds) -> dict:
    """Run :func:`oracle_trial` for every object spec and seed; per-object summaries and trials."""
    per_object = {}
    for spec in specs:
        trials = [oracle_trial(spec, seed) for seed in seeds]
        per_object[spec.name] = {
            "source": spec.source,
            "trials": len(trials),
            "success_rate": sum(t["success"] for t in trials) / len(trials),
            "mean_planning_attempts": sum(t["planning_attempts"] for t in trials) / len(trials),
            "failures": dict(Counter(t["reason"] for t in trials if not t["success"])),
            "mean_trial_wall_s": sum(t["wall_s"] for t in trials) / len(trials),
            "per_trial": trials,
        }
    return per_object


def _specs(names: list[str] | None):
    from demograsp.paths import ycb_dir
    from sim.objects import builtin_objects, folder_objects, resolve_object

    ycb = ycb_dir()
    if names:
        return [resolve_object(n, [ycb] if ycb else []) for n in names]
    specs = list(builtin_objects().values())
    if ycb is None:
        print("note: ../shared/objects/ycb is absent: YCB objects skipped", file=sys.stderr)
    else:
        specs += list(folder_objects(ycb).values())
    return specs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="", help="comma-separated names (default: built-ins + YCB)")
    parser.add_argument("--seeds", type=int, default=15, help="trials per object, seeds 0..N-1 (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=Path("out/oracle_bench.json"), help="where to write JSON")
    args = parser.parse_args()
    if args.seeds < 1:
        print("error: --seeds must be at least 1", file=sys.stderr)
        return 2

    from demograsp.errors import DemoGraspError

    try:
        specs = _specs([n for n in args.objects.split(",") if n] or None)
    except DemoGraspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seeds = list(range(args.seeds))
    t0 = time.perf_counter()
    results = oracle_benchmark(specs, seeds)
    total_s = time.perf_counter() - t0
    machine = {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
               "processor": platform.processor() or platform.machine()}

    print(f"oracle grasps, {len(seeds)} seeds per object (0..{seeds[-1]}, areas cycled), "
          f"{machine['cpus']} CPUs, {machine['platform']}, {total_s:.0f} s")
    print(f"{'object':<18} {'success':>8} {'attempts':>9} {'s/trial':>8}  failures")
    for name, r in results.items():
        failures = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "-"
        print(f"{name:<18} {100 * r['success_rate']:7.1f}% {r['mean_planning_attempts']:9.2f} "
              f"{r['mean_trial_wall_s']:8.2f}  {failures}")
    mean = sum(r["success_rate"] for r in results.values()) / len(results)
    print(f"{'mean':<18} {100 * mean:7.1f}%")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({
        "benchmark": "oracle_grasp", "seeds": seeds, "objects": list(results), "trials_per_object": len(seeds),
        "mean_success_rate": mean, "results": results, "machine": machine, "total_s": total_s,
    }, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
