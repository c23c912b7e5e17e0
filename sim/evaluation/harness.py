"""Grasp trials after the paper's protocol (SPEC "Evaluation protocol").

A trial builds a seeded scene, loads the HSR at the origin, asks a *grasp source* for
candidates and lets the physics decide. Per object: N trials, trial i with seed
``seed0 + i`` in table area ``i % 3``; report success rate and mean planning attempts.

The only grasp source in this build is the oracle (true pose + mesh): it measures the
robot, the planner and the physics, i.e. the ceiling a perception pipeline is measured
against, never the DemoGrasp pipeline itself.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

__all__ = ["TrialResult", "GRASP_SOURCES", "run_trial", "run_trials", "summarize", "format_table"]


def _oracle(scene, target):
    from sim.evaluation.oracle import oracle_grasps

    return oracle_grasps(scene, target)


# name -> callable(scene, target_name) -> list[GraspCandidate]
GRASP_SOURCES: dict[str, Callable] = {"oracle": _oracle}


@dataclass
class TrialResult:
    """One grasp trial: decided by the physics."""

    target: str
    objects: list[str]
    seed: int
    area: int | None
    success: bool
    reason: str
    planning_attempts: int
    timings_s: dict[str, float] = field(default_factory=dict)
    detail: str = ""
    lifted_m: float = 0.0  # how far the target's frame rose from its settled pose, at the end

    def to_dict(self) -> dict:
        return asdict(self)


def run_trial(specs, target: str, seed: int, area: int | None, source: str = "oracle") -> TrialResult:
    """Build the scene, grasp ``target`` with candidates from ``source``, judge by physics."""
    import pybullet as p

    from demograsp.errors import NotFoundError
    from sim.robot.grasping import execute_grasp
    from sim.robot.hsr import HSR
    from sim.world.scene import build_scene, create_world

    if source not in GRASP_SOURCES:
        raise NotFoundError(f"grasp source {source!r}: choose one of {sorted(GRASP_SOURCES)}")
    t0 = time.perf_counter()
    client = create_world()
    try:
        scene = build_scene(client, specs, seed=seed, area=area if len(specs) == 1 else None)
        robot = HSR.load(client)
        candidates = GRASP_SOURCES[source](scene, target)
        result = execute_grasp(scene, robot, target, candidates)
        lifted_m = float(scene.pose(target)[2, 3] - scene.object_named(target).T_world_object[2, 3])
    finally:
        p.disconnect(client)
    timings = dict(result.timings_s)
    timings["trial"] = time.perf_counter() - t0
    return TrialResult(target, [s.name for s in specs], seed, area, bool(result.success), result.reason,
                       int(result.planning_attempts), timings, result.detail, lifted_m)


def run_trials(names: Sequence[str], trials: int, seed0: int = 0, object_dirs=(), others: int = 0,
               source: str = "oracle", progress=None) -> list[TrialResult]:
    """``trials`` trials per object; with ``others`` > 0, each scene also holds that many
    other objects from ``names`` (multi-object scenes; the trial's target is named)."""
    from demograsp.errors import InputError
    from sim.world.objects import resolve_object

    if trials < 1:
        raise InputError(f"trials per object must be >= 1, got {trials}")
    if others < 0 or others + 1 > min(6, len(names)) and others:
        raise InputError(f"--others {others}: a scene holds at most 6 objects and needs that many distinct names "
                         f"({len(names)} given)")
    specs = {n: resolve_object(n, object_dirs) for n in names}
    results = []
    for name in names:
        for i in range(trials):
            seed = seed0 + i
            pool = [n for n in names if n != name]
            extra = [pool[(i + k) % len(pool)] for k in range(others)] if others else []
            scene_specs = [specs[name]] + [specs[n] for n in extra]
            results.append(run_trial(scene_specs, name, seed, i % 3 if not extra else None, source))
            if progress is not None:
                progress.update(1)
    return results


def summarize(results: Sequence[TrialResult]) -> list[dict]:
    """Per-object rows: trials, successes, success rate (%), mean planning attempts, failure reasons."""
    rows = []
    for name in dict.fromkeys(r.target for r in results):
        mine = [r for r in results if r.target == name]
        ok = sum(r.success for r in mine)
        fails = Counter(r.reason for r in mine if not r.success)
        rows.append({"object": name, "trials": len(mine), "successes": ok,
                     "success_rate_pct": 100.0 * ok / len(mine),
                     "mean_planning_attempts": sum(r.planning_attempts for r in mine) / len(mine),
                     "seeds": [r.seed for r in mine], "failures": dict(fails)})
    if rows:
        rows.append({"object": "mean", "trials": sum(r["trials"] for r in rows),
                     "successes": sum(r["successes"] for r in rows),
                     "success_rate_pct": sum(r["success_rate_pct"] for r in rows) / len(rows),
                     "mean_planning_attempts": sum(r["mean_planning_attempts"] for r in rows) / len(rows),
                     "seeds": [], "failures": dict(sum((Counter(r["failures"]) for r in rows), Counter()))})
    return rows


def format_table(rows: Sequence[dict]) -> str:
    lines = [f"{'object':<20} {'success':>9} {'rate %':>7} {'attempts':>9}  failures"]
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "-"
        lines.append(f"{r['object']:<20} {r['successes']:>4}/{r['trials']:<4} {r['success_rate_pct']:7.1f} "
                     f"{r['mean_planning_attempts']:9.2f}  {fails}")
    return "\n".join(lines)
