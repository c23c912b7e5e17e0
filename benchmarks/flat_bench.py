"""Flat-object benchmark: can the simulated HSR pinch objects lower than about 3 cm off the table?

Usage: python benchmarks/flat_bench.py [--trials 15] [--workers 2] [--work out/flat_bench] [--json out/flat_bench.json]

Builds flat objects in ``--work`` (never evaluation objects of the system: primitives and
generated meshes): boxes 8, 15 and 25 mm high (URDF box primitives), discs 6 and 12 mm high and
a rounded tablet 18 mm high (trimesh meshes, OBJ). Each gets ``--trials`` single-object
oracle trials (true pose and shape, so the robot side alone is measured: planner, hand,
physics), twice: with the planner as it is (the fingertip pads may close along the table
top, ``[sim.grasping] fingertip_table_touch_m``; palm, wrist and arm keep their clearance)
and with the pads held 1 cm clear of the table as before that was allowed
(``fingertip_table_touch_m = 0``, ``[sim.oracle] tip_table_clearance_m = 0.01``).

Prints a table (success and mean planning attempts per object and setting) and writes it,
with the objects' sizes, seeds and the machine, as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ROOT = Path(__file__).resolve().parent.parent


def _urdf(name: str, geometry: str, height_m: float, mass_kg: float, inertia: tuple[float, float, float]) -> str:
    ixx, iyy, izz = inertia
    origin = f'<origin xyz="0 0 {height_m / 2}"/>'
    return (
        f'<robot name="{name}"><link name="base"><contact><lateral_friction value="0.9"/></contact>'
        f'<inertial>{origin}<mass value="{mass_kg}"/>'
        f'<inertia ixx="{ixx:.3e}" iyy="{iyy:.3e}" izz="{izz:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"<visual>{origin}<geometry>{geometry}</geometry></visual>"
        f"<collision>{origin}<geometry>{geometry}</geometry></collision></link></robot>"
    )


def build_objects(folder: Path) -> dict[str, dict]:
    """Write the flat objects as ``folder/<Name>/model.urdf`` (meshes beside them); their sizes by name."""
    import numpy as np
    import trimesh

    specs = {}
    for name, (x, y, z) in {
        "FlatBox8mm": (0.09, 0.05, 0.008),
        "FlatBox15mm": (0.09, 0.06, 0.015),
        "FlatBox25mm": (0.10, 0.06, 0.025),
    }.items():
        mass = 0.06
        inertia = tuple(mass / 12 * (a * a + b * b) for a, b in ((y, z), (x, z), (x, y)))
        (folder / name).mkdir(parents=True, exist_ok=True)
        geometry = f'<box size="{x} {y} {z}"/>'
        (folder / name / "model.urdf").write_text(_urdf(name.lower(), geometry, z, mass, inertia))
        specs[name] = {"kind": "box primitive", "size_m": [x, y, z]}
    meshes = {
        "FlatDisc6mm": trimesh.creation.cylinder(radius=0.035, height=0.006, sections=48),
        "FlatDisc12mm": trimesh.creation.cylinder(radius=0.04, height=0.012, sections=48),
        "FlatTablet18mm": trimesh.creation.box(extents=(0.08, 0.055, 0.018)),
    }
    # round the tablet's vertical edges: its footprint is the Minkowski sum of a box and a circle
    corners = trimesh.creation.cylinder(radius=0.008, height=0.018, sections=24)
    points = [corners.vertices + [sx * 0.032, sy * 0.0195, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
    meshes["FlatTablet18mm"] = trimesh.convex.convex_hull(np.concatenate(points))
    for name, mesh in meshes.items():
        (folder / name).mkdir(parents=True, exist_ok=True)
        extents = mesh.bounding_box.extents
        mesh.apply_translation([0.0, 0.0, -mesh.bounds[0][2] - extents[2] / 2])  # centred on its origin
        mesh.export(folder / name / "mesh.obj")
        mass = 0.06
        inertia = tuple(float(v) for v in (mesh.moment_inertia.diagonal() * mass / max(mesh.mass, 1e-12)))
        geometry = '<mesh filename="mesh.obj"/>'
        (folder / name / "model.urdf").write_text(_urdf(name.lower(), geometry, float(extents[2]), mass, inertia))
        specs[name] = {"kind": "mesh (trimesh, OBJ)", "size_m": [round(float(e), 4) for e in extents]}
    return specs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=15, help="oracle trials per object and setting")
    parser.add_argument("--workers", type=int, default=2, help="trial processes")
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "flat_bench", help="where the objects are built")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "flat_bench.json")
    args = parser.parse_args()
    if args.trials < 1 or args.workers < 1:
        parser.error(f"--trials {args.trials} and --workers {args.workers}: both must be at least 1")

    from tqdm import tqdm

    from sim.config import GraspingConfig, OracleConfig, SimConfig
    from sim.evaluation.harness import run_trials

    folder = args.work / "objects"
    specs = build_objects(folder)
    names = list(specs)
    settings = {
        "pads along the table (as it is)": SimConfig(),
        "pads 1 cm clear (before)": SimConfig(
            grasping=GraspingConfig(fingertip_table_touch_m=0.0), oracle=OracleConfig(tip_table_clearance_m=0.01)
        ),
    }
    rows, t0 = {}, time.perf_counter()
    for label, config in settings.items():
        with tqdm(total=len(names) * args.trials, desc=label, unit="trial") as bar:
            results = run_trials(
                names,
                args.trials,
                object_dirs=[folder],
                sim_config=config,
                workers=args.workers,
                progress=bar,
            )
        for name in names:
            mine = [r for r in results if r.target == name]
            failures: dict[str, int] = {}
            for r in mine:
                if not r.success:
                    failures[r.reason] = failures.get(r.reason, 0) + 1
            rows.setdefault(name, {})[label] = {
                "success": sum(r.success for r in mine),
                "trials": len(mine),
                "mean_planning_attempts": sum(r.planning_attempts for r in mine) / len(mine),
                "failures": failures,
                "seeds": [r.seed for r in mine],
            }
    labels = list(settings)
    print(f"{'object':16s} {'height mm':>9s}  " + "  ".join(f"{label:>34s}" for label in labels))
    for name in names:
        cells = []
        for label in labels:
            r = rows[name][label]
            fails = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "-"
            cells.append(f"{r['success']:>2d}/{r['trials']} {r['mean_planning_attempts']:4.2f} att  {fails:>14s}")
        print(f"{name:16s} {1000 * specs[name]['size_m'][2]:9.0f}  " + "  ".join(f"{c:>34s}" for c in cells))
    out = {
        "benchmark": "flat objects, oracle grasps",
        "trials_per_object": args.trials,
        "objects": specs,
        "results": rows,
        "seconds": time.perf_counter() - t0,
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count()},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
