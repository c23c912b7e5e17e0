"""Grasp sources: where a trial's ranked grasp candidates come from, chosen by name.

A source is made for one world (``factory(world, sim_config)``) and answers
``propose(frame, target) -> [Proposal, ...]``, best first, poses of ``hand_palm_link`` in
the robot base frame (what a ``grasp_command`` carries). The harness never looks inside
a source, so the grasper over zenoh or a baseline plug in here without touching it.

Honesty: only a source that says ``reads_ground_truth = True`` may look at the world it
was made for (the oracle: true pose and mesh, the ceiling, never a DemoGrasp figure).
Every other source must work from the frame alone.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from demograsp import keys
from demograsp.errors import InputError, NotFoundError

__all__ = ["Proposal", "GraspSource", "OracleSource", "BaselineSource", "GrasperSource", "GRASP_SOURCES", "make_source"]


@dataclass
class Proposal:
    """One candidate grasp: ``hand_palm_link`` in the robot base frame and the opening to approach with."""

    T_base_palm: np.ndarray
    opening_m: float
    label: str = ""


class GraspSource(Protocol):
    """What the trial harness asks for candidates."""

    name: str
    reads_ground_truth: bool  # True only for the oracle
    needs_frame: bool  # whether propose() wants the head-camera frame (rendering costs ~0.15 s)

    def propose(self, frame, target: str) -> list[Proposal]:
        """Ranked candidates for ``target`` in the scene the frame shows."""
        ...


class OracleSource:
    """Candidates from the TRUE object pose and collision mesh (tests and benchmarks only).

    It reads the simulator's state, which no other source may: it measures the robot, the
    planner and the physics, the ceiling a perception pipeline is measured against.
    """

    name = "oracle"
    reads_ground_truth = True
    needs_frame = False

    def __init__(self, world, sim_config):
        self.world = world
        self.config = sim_config.oracle

    def propose(self, frame, target: str) -> list[Proposal]:
        from sim.evaluation.oracle import oracle_grasps

        T_base_world = np.linalg.inv(self.world.T_world_base)
        base_xy = self.world.T_world_base[:2, 3]
        return [
            Proposal(T_base_world @ c.T_world_palm, c.opening_m, c.label)
            for c in oracle_grasps(self.world.scene, target, base_xy, self.config)
        ]


class BaselineSource:
    """Model-free antipodal grasps from the head-camera frame alone (stand-in for 6-DoF GraspNet).

    It never looks at the world it was made for: only the frame.
    """

    name = "baseline"
    reads_ground_truth = False
    needs_frame = True

    def __init__(self, world, sim_config):
        self.config = sim_config.baseline

    def propose(self, frame, target: str) -> list[Proposal]:
        from sim.evaluation.baseline import antipodal_grasps

        return [Proposal(T, o, label) for T, o, label in antipodal_grasps(frame, self.config)]


class GrasperSource:
    """Grasp candidates from the grasper service (``grasp`` queryable): the DemoGrasp pipeline.

    It sends the frame alone (and the trial's target name); it never looks at the world.
    """

    name = "demograsp"
    reads_ground_truth = False
    needs_frame = True

    def __init__(
        self, world, sim_config, endpoint: str, namespace: str = keys.DEFAULT_NAMESPACE, timeout_s: float = 120.0
    ):
        from demograsp.transport import make_zenoh_config, open_session

        self.session = open_session(make_zenoh_config(connect=[endpoint], multicast=False))
        self.namespace = namespace
        self.timeout_s = timeout_s
        self.last_result = None

    def propose(self, frame, target: str):
        import time

        from demograsp.protocol import ErrorReport, GraspResult

        selector = f"{keys.grasp_query(self.namespace)}?target={target}"
        deadline = time.monotonic() + self.timeout_s
        while True:
            replies = list(self.session.get(selector, payload=frame.to_bytes(), timeout=self.timeout_s))
            if not replies:
                raise InputError(f"the grasper did not answer within {self.timeout_s:g} s")
            reply = replies[0]
            if reply.err is None:
                break
            report = ErrorReport.from_bytes(reply.err.payload.to_bytes())
            if report.kind == "busy" and time.monotonic() < deadline:  # e.g. no library version loaded yet
                time.sleep(0.5)
                continue
            if report.kind == "not_found":  # the library does not hold the target: no grasp
                return []
            raise InputError(f"the grasper refused the frame: {report.why}")
        result = GraspResult.from_bytes(reply.ok.payload.to_bytes())
        self.last_result = result
        return [
            Proposal(np.asarray(o.T_base_palm), float(o.opening_m), f"{o.name} {o.grasp_source}")
            for o in result.objects
            if o.name == target
        ]

    def close(self) -> None:
        self.session.close()


def _grasper(world, sim_config, **options):
    return GrasperSource(world, sim_config, **options)


# name -> factory(world, sim_config, **options) -> GraspSource
GRASP_SOURCES: dict[str, Callable] = {"demograsp": _grasper, "baseline": BaselineSource, "oracle": OracleSource}


def make_source(name: str, world, sim_config, **options):
    """The source registered under ``name`` for this world; NotFoundError lists the names.

    ``options`` go to the factory (the grasper source's ``endpoint`` and ``namespace``).
    """
    try:
        factory = GRASP_SOURCES[name]
    except KeyError:
        raise NotFoundError(f"grasp source {name!r}: choose one of {', '.join(sorted(GRASP_SOURCES))}") from None
    return factory(world, sim_config, **options)
