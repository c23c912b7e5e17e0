"""Render time of the HSR head camera (640x480 RGB + depth + segmentation, TinyRenderer).

Usage: python benchmarks/render_bench.py [--frames N] [--objects a,b] [--json out/render_bench.json]

Prints the median / min / max seconds per frame for a table scene seen from the robot's
head, with and without the depth-noise model, and writes the figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20, help="frames timed per setting (default: %(default)s)")
    parser.add_argument("--objects", default="mug,duck,block", help="objects on the table")
    parser.add_argument("--json", type=Path, default=Path("out/render_bench.json"), help="where to write JSON")
    args = parser.parse_args()

    from sim.camera import HSR_HEAD_INTRINSICS, DepthNoise, render
    from sim.world import SimWorld, WorldConfig

    world = SimWorld.create(WorldConfig(objects=args.objects.split(","), seed=0))
    results = {}
    try:
        T = world.robot.T_world_camera()
        rng = __import__("numpy").random.default_rng(0)
        for label, noise in (("exact depth", None), ("with depth noise", DepthNoise())):
            render(world.client, T, HSR_HEAD_INTRINSICS, noise=noise, rng=rng)  # warm-up
            times = []
            for _ in range(args.frames):
                t0 = time.perf_counter()
                render(world.client, T, HSR_HEAD_INTRINSICS, noise=noise, rng=rng)
                times.append(time.perf_counter() - t0)
            results[label] = {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
                              "frames": args.frames}
    finally:
        world.close()
    machine = {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
               "processor": platform.processor() or platform.machine()}
    print(f"render time per {HSR_HEAD_INTRINSICS.width}x{HSR_HEAD_INTRINSICS.height} frame "
          f"(objects: {args.objects}; {machine['cpus']} CPUs, {machine['platform']})")
    print(f"{'setting':<18} {'median s':>9} {'min s':>7} {'max s':>7} {'frames':>6}")
    for label, r in results.items():
        print(f"{label:<18} {r['median_s']:9.3f} {r['min_s']:7.3f} {r['max_s']:7.3f} {r['frames']:6d}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "render", "objects": args.objects.split(","),
                                     "width": HSR_HEAD_INTRINSICS.width, "height": HSR_HEAD_INTRINSICS.height,
                                     "results": results, "machine": machine}, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
