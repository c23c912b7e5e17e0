"""The evaluation scene: a table 1 m in front of the robot with objects settled on it.

World frame: PyBullet world, z up, the robot's base at the origin facing +x. The table
is a static box whose top is at z = 0.45 m, x 0.7..1.3, y -0.5..0.5. Objects are put at
a seeded random position and yaw on the front half (x 0.7..1.0), which is split along y
into three equal areas 0, 1, 2 (single-object trials cycle them, see :func:`trial_area`),
dropped from just above the table and left to settle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from demograsp.errors import InputError, NotFoundError
from demograsp.geometry import yaw_pose
from sim.config import PhysicsConfig, SceneConfig, TableConfig
from sim.world.objects import ObjectSpec, load_object, object_mesh, object_pose, set_object_pose
from sim.world.placement import Footprint, sample_placements

__all__ = [
    "table_area",
    "trial_area",
    "PlacedObject",
    "Scene",
    "create_world",
    "add_table",
    "build_scene",
    "SceneKind",
    "SCENES",
    "scene_kind",
]


def table_area(area: int | None, table: TableConfig = TableConfig()) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) allowed for object centres in an area of the front half.

    Args:
        area: 0, 1 or 2 (y from -0.5 to 0.5 in thirds), or None for the whole front half.
        table: the table's geometry.

    Raises:
        InputError: area is not 0, 1, 2 or None.
    """
    count = table.area_count
    if area is not None and (isinstance(area, bool) or area not in range(count)):
        raise InputError(
            f"area {area!r} is not one of {', '.join(map(str, range(count)))} "
            "(the parts of the table's front half along y)"
        )
    (x0, x1), (y0, y1) = table.x_m, table.y_m
    width = (y1 - y0) / count
    y_lo, y_hi = (y0, y1) if area is None else (y0 + area * width, y0 + (area + 1) * width)
    # the margin applies only along the table's own edges, not between areas
    margin = table.area_margin_m
    return x0 + margin, (x0 + x1) / 2, max(y_lo, y0 + margin), min(y_hi, y1 - margin)


def trial_area(trial: int, table: TableConfig = TableConfig()) -> int:
    """The area single-object trial ``trial`` uses: trials cycle over the areas (0, 1, 2, 0, ...)."""
    return trial % table.area_count


@dataclass
class PlacedObject:
    """An object in a scene: ``T_world_object`` is its pose right after settling."""

    name: str
    spec: ObjectSpec
    body_id: int
    T_world_object: np.ndarray


@dataclass
class Scene:
    """A built scene: the world it lives in, the table, the settled objects."""

    client: int
    table_id: int
    objects: list[PlacedObject]
    seed: int
    area: int | None
    settle_steps: int = field(default=0)
    table: TableConfig = field(default_factory=TableConfig)
    time_step_s: float = PhysicsConfig().time_step_s

    def object_named(self, name: str) -> PlacedObject:
        """The placed object with this name; NotFoundError lists the scene's objects."""
        for placed in self.objects:
            if placed.name == name:
                return placed
        raise NotFoundError(f"no object {name!r} in this scene; it holds {', '.join(o.name for o in self.objects)}")

    def pose(self, name: str) -> np.ndarray:
        """The object's current T_world_object, read from the physics."""
        return object_pose(self.client, self.object_named(name).body_id)

    def obstacle_ids(self, exclude: str | None = None) -> list[int]:
        """Body ids of the table and every object except ``exclude`` (for collision checks)."""
        return [self.table_id] + [o.body_id for o in self.objects if o.name != exclude]


def create_world(gui: bool = False, physics: PhysicsConfig = PhysicsConfig()) -> int:
    """A new PyBullet world: DIRECT (or GUI) client, gravity, the physics step, ground plane.

    Returns:
        The PyBullet physics client id.
    """
    import pybullet as p
    import pybullet_data

    client = p.connect(p.GUI if gui else p.DIRECT)
    p.setGravity(0, 0, physics.gravity_m_s2, physicsClientId=client)
    p.setTimeStep(physics.time_step_s, physicsClientId=client)
    p.setPhysicsEngineParameter(numSolverIterations=physics.solver_iterations, physicsClientId=client)
    p.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf", physicsClientId=client)
    return client


def time_step_s(client: int) -> float:
    """The physics step of a world, read from PyBullet (the one place it is set is :func:`create_world`)."""
    import pybullet as p

    return float(p.getPhysicsEngineParameters(physicsClientId=client)["fixedTimeStep"])


def add_table(client: int, table: TableConfig = TableConfig()) -> int:
    """Add the static table box (top at ``table.top_z_m``, reaching the floor); returns its body id."""
    import pybullet as p

    (x0, x1), (y0, y1), top = table.x_m, table.y_m, table.top_z_m
    half = [(x1 - x0) / 2, (y1 - y0) / 2, top / 2]
    centre = [(x0 + x1) / 2, (y0 + y1) / 2, top / 2]
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.72, 0.58, 0.42, 1], physicsClientId=client)
    body = p.createMultiBody(0, collision, visual, centre, physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=table.friction, physicsClientId=client)
    return body


def _drop(client: int, specs: Sequence[ObjectSpec], placements, top_z_m: float, gap_m: float) -> list[int]:
    """Load the objects at their placements, collision bottoms just above the table."""
    import pybullet as p

    bodies = []
    for spec, place in zip(specs, placements):
        T = yaw_pose(place.x, place.y, top_z_m + 0.5, place.yaw)
        body = load_object(client, spec, T)
        # the collision AABB (not the visual mesh) decides where physics sees the bottom
        bottom_z = p.getAABB(body, -1, physicsClientId=client)[0][2]
        T[2, 3] += top_z_m + gap_m - bottom_z
        set_object_pose(client, body, T)
        bodies.append(body)
    return bodies


def _settle(client: int, bodies: Sequence[int], config: SceneConfig) -> int:
    """Step until every body is still or ``config.settle_s`` has passed; returns the steps taken."""
    import pybullet as p

    max_steps, steps, chunk = int(round(config.settle_s / time_step_s(client))), 0, 12
    while steps < max_steps:
        for _ in range(min(chunk, max_steps - steps)):
            p.stepSimulation(physicsClientId=client)
        steps += min(chunk, max_steps - steps)
        velocities = [p.getBaseVelocity(b, physicsClientId=client) for b in bodies]
        if steps >= 2 * chunk and all(
            np.linalg.norm(v) < config.still_linear_m_s and np.linalg.norm(w) < config.still_angular_rad_s
            for v, w in velocities
        ):
            break
    return steps


def _scene_problem(
    client: int,
    table_id: int,
    names: Sequence[str],
    bodies: Sequence[int],
    vertices: Sequence[np.ndarray],
    table: TableConfig,
    limit_m: float,
) -> str | None:
    """Why a settled scene is unusable (interpenetration, object off the table), or None.

    ``vertices`` are each object's visual mesh vertices in its own frame: the lowest
    one in the world says whether the object fell (AABBs of tilted objects are too loose).
    """
    import pybullet as p

    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            points = p.getClosestPoints(a, bodies[j], 0.0, physicsClientId=client)
            if any(pt[8] < -limit_m for pt in points):
                return f"{names[i]} and {names[j]} interpenetrate"
        touching = p.getContactPoints(a, table_id, physicsClientId=client)
        if any(pt[8] < -limit_m for pt in touching):
            return f"{names[i]} sinks into the table"
        T = object_pose(client, a)
        lowest_z = float((vertices[i] @ T[:3, :3].T)[:, 2].min() + T[2, 3])
        x, y = T[:2, 3]
        (x0, x1), (y0, y1) = table.x_m, table.y_m
        on_table = x0 < x < x1 and y0 < y < y1 and lowest_z > table.top_z_m - 0.01
        if not (touching and on_table):
            return f"{names[i]} is not resting on the table"
    return None


def build_scene(
    client: int,
    specs: Sequence[ObjectSpec],
    seed: int,
    area: int | None = None,
    config: SceneConfig = SceneConfig(),
    table: TableConfig = TableConfig(),
) -> Scene:
    """Add the table and 1 to ``config.max_objects`` objects, placed at random and settled.

    Every object gets a random position (its footprint centre inside ``table_area(area)``)
    and yaw, drawn from ``numpy.random.default_rng(seed)``; footprints never overlap.
    Objects stand in their URDF frame's upright pose, are dropped from just above the
    table and stepped until still (at most ``config.settle_s`` of simulated time). A settled
    scene with interpenetrating objects or one off the table is redrawn.

    Args:
        client: a world from :func:`create_world` (the table is added here).
        specs: the objects, distinct names, 1 to ``config.max_objects`` of them.
        seed: the scene seed; the same seed and objects give the same scene.
        area: 0, 1, 2 to confine the objects to one third of the front half, None for all of it.
        config: placement and settling.
        table: the table's geometry.

    Raises:
        InputError: no objects, too many, a repeated name, a bad area, or objects that do not fit.
        FormatError: an object's files cannot be read.
    """
    import pybullet as p

    if not 1 <= len(specs) <= config.max_objects:
        raise InputError(f"a scene holds 1 to {config.max_objects} objects, got {len(specs)}")
    names = [s.name for s in specs]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(f"object names must be distinct in a scene; repeated: {', '.join(repeated)}")
    region = table_area(area, table)
    rng = np.random.default_rng(seed)
    vertices = [np.asarray(object_mesh(spec).vertices) for spec in specs]
    footprints = [Footprint(s.name, v[:, :2].min(axis=0), v[:, :2].max(axis=0)) for s, v in zip(specs, vertices)]
    table_id = add_table(client, table)
    (x0, x1), (y0, y1) = table.x_m, table.y_m
    table_top = (x0 + 0.01, x1 - 0.01, y0 + 0.01, y1 - 0.01)
    problem = None
    for _ in range(config.placement_attempts):
        placements = sample_placements(footprints, region, table_top, rng)
        bodies = _drop(client, specs, placements, table.top_z_m, config.drop_gap_m)
        steps = _settle(client, bodies, config)
        problem = _scene_problem(client, table_id, names, bodies, vertices, table, config.penetration_limit_m)
        if problem is None:
            placed = [PlacedObject(s.name, s, b, object_pose(client, b)) for s, b in zip(specs, bodies)]
            return Scene(client, table_id, placed, seed, area, steps, table, time_step_s(client))
        for body in bodies:
            p.removeBody(body, physicsClientId=client)
    raise InputError(
        f"could not settle objects {', '.join(names)} with seed {seed} after {config.placement_attempts} draws "
        f"(last: {problem}); try another seed or fewer objects"
    )


@dataclass(frozen=True)
class SceneKind:
    """A named way of building scenes (chosen by name from :data:`SCENES`)."""

    name: str
    description: str
    min_objects: int
    max_objects: int | None  # None: as many as the scene config allows

    def build(
        self,
        client: int,
        specs: Sequence[ObjectSpec],
        seed: int,
        area: int | None = None,
        config: SceneConfig = SceneConfig(),
        table: TableConfig = TableConfig(),
    ) -> Scene:
        """Check the object count for this kind, then :func:`build_scene`."""
        most = config.max_objects if self.max_objects is None else self.max_objects
        if not self.min_objects <= len(specs) <= most:
            wanted = str(most) if self.min_objects == most else f"{self.min_objects} to {most}"
            raise InputError(f"scene kind {self.name!r} takes {wanted} objects, got {len(specs)}")
        return build_scene(client, specs, seed, area=area, config=config, table=table)


SCENES: dict[str, SceneKind] = {
    "single": SceneKind("single", "one object in one of the table areas (trials cycle them), as in the paper", 1, 1),
    "multi": SceneKind("multi", "several objects spread over the front half without overlap", 2, None),
}


def scene_kind(name: str) -> SceneKind:
    """The scene kind registered under ``name``; NotFoundError lists the kinds."""
    try:
        return SCENES[name]
    except KeyError:
        raise NotFoundError(f"unknown scene kind {name!r}; choose one of {', '.join(SCENES)}") from None
