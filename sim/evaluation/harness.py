"""Grasp trials after the paper's protocol (SPEC "Evaluation protocol"): one harness.

A trial is one :meth:`sim.world.world.SimWorld.reset` (the one implementation of the
protocol's set-up: seeded scene, robot at the origin looking at the table) and one grasp
source (:mod:`sim.evaluation.sources`): the source ranks candidates, the world executes
them as a ``grasp_command`` and the physics decides. Per object: N trials, trial i with
seed ``seed0 + i`` in the trial area of i (areas cycled); report success rate and mean
planning attempts.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import Counter
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

__all__ = [
    "TrialResult",
    "TrialJob",
    "trial_jobs",
    "trial_image_name",
    "run_trial",
    "run_trials",
    "summarize",
    "format_table",
]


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


def run_trial(
    world, source, target: str, seed: int, area: int | None, objects: Sequence[str], image_path=None
) -> TrialResult:
    """Reset ``world`` for one trial, ask ``source`` for candidates, execute them, judge by physics.

    ``image_path``: a picture of the grasp at the moment the fingers close is saved there.
    """
    from demograsp.protocol import GraspCommand

    t0 = time.perf_counter()
    world.reset(seed=seed, area=area, objects=objects)
    frame = world.capture() if source.needs_frame else None
    t1 = time.perf_counter()
    proposals = source.propose(frame, target)
    t_perception = time.perf_counter() - t1
    command = GraspCommand(target, [c.T_base_palm for c in proposals], [c.opening_m for c in proposals])
    closed = (lambda: world.snapshot(image_path, target)) if image_path is not None else None
    outcome = world.execute(command, budget_s=math.inf, on_closed=closed)  # not dependent on machine load
    placed = world.scene.object_named(target)
    lifted_m = float(world.scene.pose(target)[2, 3] - placed.T_world_object[2, 3])
    timings = dict(outcome.timings_s)
    timings["perception"] = t_perception
    timings["trial"] = time.perf_counter() - t0
    return TrialResult(
        target,
        list(objects),
        seed,
        area,
        bool(outcome.success),
        outcome.reason,
        int(outcome.planning_attempts),
        timings,
        outcome.detail,
        lifted_m,
    )


@dataclass(frozen=True)
class TrialJob:
    """One trial to run: which object, which scene."""

    target: str
    seed: int
    area: int | None
    objects: tuple[str, ...]


def trial_jobs(names: Sequence[str], trials: int, seed0: int, others: int, table) -> list[TrialJob]:
    """The protocol's trials in order: per object, trial i with seed ``seed0 + i``, areas cycled
    (single object) or ``others`` other objects drawn in turn from ``names`` (multi-object).
    """
    from sim.world.scene import trial_area

    jobs = []
    for name in names:
        pool = [n for n in names if n != name]
        for i in range(trials):
            extra = tuple(pool[(i + k) % len(pool)] for k in range(others))
            area = trial_area(i, table) if not extra else None
            jobs.append(TrialJob(name, seed0 + i, area, (name, *extra)))
    return jobs


class _Runner:
    """A world and a grasp source of its own (one per worker process)."""

    def __init__(self, names, object_dirs, seed0, source, sim_config, options, images_dir=None):
        from sim.evaluation.sources import make_source
        from sim.world.world import SimWorld, WorldConfig

        self.world = SimWorld(WorldConfig(objects=list(names), object_dirs=list(object_dirs), seed=seed0), sim_config)
        self.source = make_source(source, self.world, sim_config, **options)
        self.images_dir = images_dir

    def __call__(self, job: TrialJob) -> TrialResult:
        image = None
        if self.images_dir is not None:
            from pathlib import Path

            Path(self.images_dir).mkdir(parents=True, exist_ok=True)
            image = Path(self.images_dir) / trial_image_name(job)
        return run_trial(self.world, self.source, job.target, job.seed, job.area, job.objects, image)

    def close(self) -> None:
        self.world.close()
        close = getattr(self.source, "close", None)
        if close is not None:
            close()


_WORKER: _Runner | None = None


def trial_image_name(job: TrialJob) -> str:
    return f"{job.target}_seed{job.seed}.png"


def _start_worker(names, object_dirs, seed0, source, sim_config_json, options, images_dir) -> None:
    global _WORKER
    from sim.config import SimConfig

    _WORKER = _Runner(names, object_dirs, seed0, source, SimConfig.model_validate(sim_config_json), options, images_dir)


def _work(job: TrialJob) -> TrialResult:
    return _WORKER(job)


@contextmanager
def _ignoring_ctrl_c():
    """SIGINT ignored while in the block (from the main thread; elsewhere nothing changes).

    Ctrl-C in a terminal reaches every process of the foreground group: worker processes
    started inside the block ignore it (an ignored signal stays ignored in a spawned
    Python), so the parent alone stops, terminates them and says so in one line, instead
    of each worker printing a KeyboardInterrupt traceback.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_trials(
    names: Sequence[str],
    trials: int,
    seed0: int = 0,
    object_dirs=(),
    others: int = 0,
    source: str = "oracle",
    progress=None,
    sim_config=None,
    workers: int = 1,
    source_options: dict | None = None,
    images_dir=None,
) -> list[TrialResult]:
    """``trials`` trials per object; with ``others`` > 0, each scene also holds that many
    other objects from ``names`` (multi-object scenes; the trial's target is named).

    With ``workers`` > 1 the trials run in that many processes, each with its own simulator
    and grasp source; every trial depends only on its own seed, so the results are the same
    as a serial run's, in the same order. ``source_options`` go to the grasp source's
    factory (e.g. the grasper service's endpoint); with ``images_dir`` every trial leaves a
    picture of its grasp at the moment the fingers close there.
    """
    from demograsp.errors import InputError
    from sim.config import SimConfig

    sim_config = sim_config or SimConfig()
    most = sim_config.scene.max_objects
    if trials < 1:
        raise InputError(f"trials per object must be >= 1, got {trials}")
    if not 1 <= workers <= 64:
        raise InputError(f"--workers {workers}: must be 1 to 64 processes")
    if others < 0 or others and others + 1 > min(most, len(names)):
        raise InputError(
            f"--others {others}: a scene holds at most {most} objects and needs that many distinct "
            f"names ({len(names)} given)"
        )
    jobs = trial_jobs(names, trials, seed0, others, sim_config.table)
    results = []
    if workers == 1:
        runner = _Runner(names, object_dirs, seed0, source, sim_config, source_options or {}, images_dir)
        try:
            for job in jobs:
                results.append(runner(job))
                if progress is not None:
                    progress.update(1)
        finally:
            runner.close()
        return results
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # PyBullet and zenoh do not survive a fork
    args = (
        list(names),
        [str(d) for d in object_dirs],
        seed0,
        source,
        sim_config.model_dump(mode="json"),
        source_options or {},
        None if images_dir is None else str(images_dir),
    )
    with _ignoring_ctrl_c():  # the workers inherit SIGINT ignored: a terminal's Ctrl-C is the parent's to handle
        pool = ctx.Pool(workers, initializer=_start_worker, initargs=args)
    with pool:  # leaving it, by the end or by an interrupt, terminates the workers
        for result in pool.imap(_work, jobs):
            results.append(result)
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
        rows.append(
            {
                "object": name,
                "trials": len(mine),
                "successes": ok,
                "success_rate_pct": 100.0 * ok / len(mine),
                "mean_planning_attempts": sum(r.planning_attempts for r in mine) / len(mine),
                "seeds": [r.seed for r in mine],
                "failures": dict(fails),
            }
        )
    if rows:
        rows.append(
            {
                "object": "mean",
                "trials": sum(r["trials"] for r in rows),
                "successes": sum(r["successes"] for r in rows),
                "success_rate_pct": sum(r["success_rate_pct"] for r in rows) / len(rows),
                "mean_planning_attempts": sum(r["mean_planning_attempts"] for r in rows) / len(rows),
                "seeds": [],
                "failures": dict(sum((Counter(r["failures"]) for r in rows), Counter())),
            }
        )
    return rows


def format_table(rows: Sequence[dict]) -> str:
    lines = [f"{'object':<20} {'success':>9} {'rate %':>7} {'attempts':>9}  failures"]
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "-"
        lines.append(
            f"{r['object']:<20} {r['successes']:>4}/{r['trials']:<4} {r['success_rate_pct']:7.1f} "
            f"{r['mean_planning_attempts']:9.2f}  {fails}"
        )
    return "\n".join(lines)
