"""Simulator benchmark: head-camera render time and the oracle-grasp ceiling per object.

Usage: python benchmarks/sim_bench.py [--frames 20] [--trials 15] [--objects a,b] [--json out/sim_bench.json]

1. Render time per 640x480 head-camera frame (RGB + depth + segmentation, TinyRenderer),
   median of ``--frames`` frames of a table scene, with and without the depth-noise model.
2. Oracle grasps: for every object (the built-ins and, when ../shared/objects/ycb is
   present, the YCB objects), ``--trials`` single-object trials, trial i with seed i in
   table area i % 3 (the paper's protocol); candidates come from the object's TRUE pose
   and mesh (no perception) and the physics decides. This measures the robot model,
   planner and physics: the ceiling any perception-based grasp can reach here.

Prints both tables and writes them, with seeds, sizes and the machine, as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def render_benchmark(objects: list[str], frames: int) -> dict:
    import numpy as np

    from demograsp.camera import HSR_HEAD_INTRINSICS
    from sim.world.render import DepthNoise, render
    from sim.world.world import SimWorld, WorldConfig

    world = SimWorld.create(WorldConfig(objects=objects, seed=0))
    results = {}
    try:
        T = world.robot.T_world_camera()
        rng = np.random.default_rng(0)
        for label, noise in (("exact depth", None), ("with depth noise", DepthNoise())):
            render(world.client, T, HSR_HEAD_INTRINSICS, noise=noise, rng=rng)  # warm-up
            times = []
            for _ in range(frames):
                t0 = time.perf_counter()
                render(world.client, T, HSR_HEAD_INTRINSICS, noise=noise, rng=rng)
                times.append(time.perf_counter() - t0)
            results[label] = {
                "median_s": statistics.median(times),
                "min_s": min(times),
                "max_s": max(times),
                "frames": frames,
            }
    finally:
        world.close()
    return results


def _object_names(names: list[str]) -> tuple[list[str], list[Path]]:
    from demograsp.paths import ycb_dir
    from sim.world.objects import builtin_objects, folder_objects

    ycb = ycb_dir()
    dirs = [ycb] if ycb else []
    if names:
        return names, dirs
    all_names = sorted(builtin_objects())
    if ycb is None:
        print("note: ../shared/objects/ycb is absent: YCB objects skipped", file=sys.stderr)
    else:
        all_names += sorted(folder_objects(ycb))
    return all_names, dirs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="", help="comma-separated names (default: built-ins + YCB)")
    parser.add_argument("--trials", type=int, default=15, help="oracle trials per object (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=20, help="frames timed per render setting (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=Path("out/sim_bench.json"), help="where to write JSON")
    args = parser.parse_args()

    from demograsp.errors import DemoGraspError
    from demograsp.progress import progress_bar
    from sim.commands.evaluate import machine_info
    from sim.evaluation.harness import format_table, run_trials, summarize

    if args.trials < 1 or args.frames < 1:
        print("error: --trials and --frames must be at least 1", file=sys.stderr)
        return 2
    try:
        names, dirs = _object_names([n for n in args.objects.split(",") if n])
        machine = machine_info()
        render = render_benchmark(["mug", "duck", "block"], args.frames)
        t0 = time.perf_counter()
        with progress_bar(len(names) * args.trials, "oracle trials", unit="trial") as bar:
            trials = run_trials(names, args.trials, 0, dirs, progress=bar)
        oracle_s = time.perf_counter() - t0
    except DemoGraspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = summarize(trials)

    print(f"machine: {machine['cpus']} CPUs, {machine['platform']}, Python {machine['python']}")
    print("\nrender time per 640x480 head-camera frame (mug, duck, block on the table)")
    print(f"{'setting':<18} {'median s':>9} {'min s':>7} {'max s':>7} {'frames':>6}")
    for label, r in render.items():
        print(f"{label:<18} {r['median_s']:9.3f} {r['min_s']:7.3f} {r['max_s']:7.3f} {r['frames']:6d}")
    print(
        f"\noracle grasps: {args.trials} trials per object, seeds 0..{args.trials - 1}, areas cycled; {oracle_s:.0f} s"
    )
    print(format_table(rows))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(
        json.dumps(
            {
                "benchmark": "sim",
                "machine": machine,
                "render": render,
                "oracle": {
                    "trials_per_object": args.trials,
                    "seeds": list(range(args.trials)),
                    "summary": rows,
                    "trials": [t.to_dict() for t in trials],
                    "total_s": oracle_s,
                },
            },
            indent=2,
        )
    )
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
