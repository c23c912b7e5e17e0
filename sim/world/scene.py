"""The evaluation scene: a table 1 m in front of the robot with objects settled on it.

World frame: PyBullet world, z up, the robot's base at the origin facing +x. The table
is a static box whose top is at z = 0.45 m, x 0.7..1.3, y -0.5..0.5. Objects are put at
a seeded random position and yaw on the front half (x 0.7..1.0), which is split along y
into three equal areas 0, 1, 2 (single-object trials cycle them, see :func:`trial_area`),
dropped from just above the table and left to settle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from demograsp.errors import InputError, NotFoundError
from demograsp.geometry import yaw_pose
from sim.world.objects import ObjectSpec, load_object, object_mesh, object_pose, set_object_pose
from sim.world.placement import Footprint, sample_placements

__all__ = [
    "TABLE_TOP_Z",
    "TABLE_X",
    "TABLE_Y",
    "TABLE_CENTER_XY",
    "TABLE_FRICTION",
    "AREA_COUNT",
    "AREA_MARGIN_M",
    "MAX_OBJECTS",
    "TIME_STEP_S",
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

TABLE_TOP_Z = 0.45
TABLE_X = (0.7, 1.3)
TABLE_Y = (-0.5, 0.5)
TABLE_CENTER_XY = ((TABLE_X[0] + TABLE_X[1]) / 2, (TABLE_Y[0] + TABLE_Y[1]) / 2)
TABLE_FRICTION = 0.8
AREA_COUNT = 3
AREA_MARGIN_M = 0.08  # kept free along the table edges so objects stay reachable and on the table
MAX_OBJECTS = 6
TIME_STEP_S = 1.0 / 240.0
GRAVITY = -9.81
DROP_GAP_M = 0.003  # collision bottom above the table top when released
PENETRATION_LIMIT_M = 0.002
STILL_LINEAR_M_S = 0.005
STILL_ANGULAR_RAD_S = 0.05
PLACEMENT_ATTEMPTS = 5


def table_area(area: int | None) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) allowed for object centres in an area of the front half.

    Args:
        area: 0, 1 or 2 (y from -0.5 to 0.5 in thirds), or None for the whole front half.

    Raises:
        InputError: area is not 0, 1, 2 or None.
    """
    if area is not None and (isinstance(area, bool) or area not in range(AREA_COUNT)):
        raise InputError(f"area {area!r} is not one of 0, 1, 2 (the thirds of the table's front half along y)")
    x_front, x_back = TABLE_X[0], (TABLE_X[0] + TABLE_X[1]) / 2
    width = (TABLE_Y[1] - TABLE_Y[0]) / AREA_COUNT
    y_lo, y_hi = TABLE_Y if area is None else (TABLE_Y[0] + area * width, TABLE_Y[0] + (area + 1) * width)
    # the margin applies only along the table's own edges, not between areas
    return (
        x_front + AREA_MARGIN_M,
        x_back,
        max(y_lo, TABLE_Y[0] + AREA_MARGIN_M),
        min(y_hi, TABLE_Y[1] - AREA_MARGIN_M),
    )


def trial_area(trial: int) -> int:
    """The area a single-object trial uses: trials cycle over areas 0, 1, 2."""
    return trial % AREA_COUNT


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


def create_world(gui: bool = False) -> int:
    """A new PyBullet world: DIRECT (or GUI) client, gravity, 1/240 s step, ground plane.

    Returns:
        The PyBullet physics client id.
    """
    import pybullet as p
    import pybullet_data

    client = p.connect(p.GUI if gui else p.DIRECT)
    p.setGravity(0, 0, GRAVITY, physicsClientId=client)
    p.setTimeStep(TIME_STEP_S, physicsClientId=client)
    p.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf", physicsClientId=client)
    return client


def add_table(client: int) -> int:
    """Add the static table box (top at TABLE_TOP_Z, reaching the floor); returns its body id."""
    import pybullet as p

    half = [(TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2, TABLE_TOP_Z / 2]
    centre = [(TABLE_X[0] + TABLE_X[1]) / 2, (TABLE_Y[0] + TABLE_Y[1]) / 2, TABLE_TOP_Z / 2]
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.72, 0.58, 0.42, 1], physicsClientId=client)
    table = p.createMultiBody(0, collision, visual, centre, physicsClientId=client)
    p.changeDynamics(table, -1, lateralFriction=TABLE_FRICTION, physicsClientId=client)
    return table


def _drop(client: int, specs: Sequence[ObjectSpec], placements) -> list[int]:
    """Load the objects at their placements, collision bottoms just above the table."""
    import pybullet as p

    bodies = []
    for spec, place in zip(specs, placements):
        T = yaw_pose(place.x, place.y, TABLE_TOP_Z + 0.5, place.yaw)
        body = load_object(client, spec, T)
        # the collision AABB (not the visual mesh) decides where physics sees the bottom
        bottom_z = p.getAABB(body, -1, physicsClientId=client)[0][2]
        T[2, 3] += TABLE_TOP_Z + DROP_GAP_M - bottom_z
        set_object_pose(client, body, T)
        bodies.append(body)
    return bodies


def _settle(client: int, bodies: Sequence[int], settle_s: float) -> int:
    """Step until every body is still or ``settle_s`` has passed; returns the steps taken."""
    import pybullet as p

    max_steps, steps, chunk = int(round(settle_s / TIME_STEP_S)), 0, 12
    while steps < max_steps:
        for _ in range(min(chunk, max_steps - steps)):
            p.stepSimulation(physicsClientId=client)
        steps += min(chunk, max_steps - steps)
        velocities = [p.getBaseVelocity(b, physicsClientId=client) for b in bodies]
        if steps >= 2 * chunk and all(
            np.linalg.norm(v) < STILL_LINEAR_M_S and np.linalg.norm(w) < STILL_ANGULAR_RAD_S for v, w in velocities
        ):
            break
    return steps


def _scene_problem(
    client: int, table_id: int, names: Sequence[str], bodies: Sequence[int], vertices: Sequence[np.ndarray]
) -> str | None:
    """Why a settled scene is unusable (interpenetration, object off the table), or None.

    ``vertices`` are each object's visual mesh vertices in its own frame: the lowest
    one in the world says whether the object fell (AABBs of tilted objects are too loose).
    """
    import pybullet as p

    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            points = p.getClosestPoints(a, bodies[j], 0.0, physicsClientId=client)
            if any(pt[8] < -PENETRATION_LIMIT_M for pt in points):
                return f"{names[i]} and {names[j]} interpenetrate"
        touching = p.getContactPoints(a, table_id, physicsClientId=client)
        if any(pt[8] < -PENETRATION_LIMIT_M for pt in touching):
            return f"{names[i]} sinks into the table"
        T = object_pose(client, a)
        lowest_z = float((vertices[i] @ T[:3, :3].T)[:, 2].min() + T[2, 3])
        x, y = T[:2, 3]
        on_table = TABLE_X[0] < x < TABLE_X[1] and TABLE_Y[0] < y < TABLE_Y[1] and lowest_z > TABLE_TOP_Z - 0.01
        if not (touching and on_table):
            return f"{names[i]} is not resting on the table"
    return None


def build_scene(
    client: int, specs: Sequence[ObjectSpec], seed: int, area: int | None = None, settle_s: float = 1.0
) -> Scene:
    """Add the table and 1 to 6 objects, placed at random and settled.

    Every object gets a random position (its footprint centre inside ``table_area(area)``)
    and yaw, drawn from ``numpy.random.default_rng(seed)``; footprints never overlap.
    Objects stand in their URDF frame's upright pose, are dropped from just above the
    table and stepped until still (at most ``settle_s`` of simulated time). A settled
    scene with interpenetrating objects or one off the table is redrawn.

    Args:
        client: a world from :func:`create_world` (the table is added here).
        specs: the objects, distinct names, 1 to MAX_OBJECTS of them.
        seed: the scene seed; the same seed and objects give the same scene.
        area: 0, 1, 2 to confine the objects to one third of the front half, None for all of it.
        settle_s: simulated time allowed for settling.

    Raises:
        InputError: no objects, too many, a repeated name, a bad area or settle time,
            or objects that do not fit.
        FormatError: an object's files cannot be read.
    """
    import pybullet as p

    if not 1 <= len(specs) <= MAX_OBJECTS:
        raise InputError(f"a scene holds 1 to {MAX_OBJECTS} objects, got {len(specs)}")
    names = [s.name for s in specs]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(f"object names must be distinct in a scene; repeated: {', '.join(repeated)}")
    if not settle_s >= 0:
        raise InputError(f"settle time {settle_s!r} s must be >= 0")
    region = table_area(area)
    rng = np.random.default_rng(seed)
    vertices = [np.asarray(object_mesh(spec).vertices) for spec in specs]
    footprints = [Footprint(s.name, v[:, :2].min(axis=0), v[:, :2].max(axis=0)) for s, v in zip(specs, vertices)]
    table = add_table(client)
    table_top = (TABLE_X[0] + 0.01, TABLE_X[1] - 0.01, TABLE_Y[0] + 0.01, TABLE_Y[1] - 0.01)
    problem = None
    for _ in range(PLACEMENT_ATTEMPTS):
        placements = sample_placements(footprints, region, table_top, rng)
        bodies = _drop(client, specs, placements)
        steps = _settle(client, bodies, settle_s)
        problem = _scene_problem(client, table, names, bodies, vertices)
        if problem is None:
            placed = [PlacedObject(s.name, s, b, object_pose(client, b)) for s, b in zip(specs, bodies)]
            return Scene(client, table, placed, seed, area, steps)
        for body in bodies:
            p.removeBody(body, physicsClientId=client)
    raise InputError(
        f"could not settle objects {', '.join(names)} with seed {seed} after {PLACEMENT_ATTEMPTS} draws "
        f"(last: {problem}); try another seed or fewer objects"
    )


@dataclass(frozen=True)
class SceneKind:
    """A named way of building scenes (chosen by name from :data:`SCENES`)."""

    name: str
    description: str
    min_objects: int
    max_objects: int

    def build(
        self, client: int, specs: Sequence[ObjectSpec], seed: int, area: int | None = None, settle_s: float = 1.0
    ) -> Scene:
        """Check the object count for this kind, then :func:`build_scene`."""
        if not self.min_objects <= len(specs) <= self.max_objects:
            wanted = f"{self.min_objects} to {self.max_objects}"
            if self.min_objects == self.max_objects:
                wanted = str(self.min_objects)
            raise InputError(f"scene kind {self.name!r} takes {wanted} objects, got {len(specs)}")
        return build_scene(client, specs, seed, area=area, settle_s=settle_s)


SCENES: dict[str, SceneKind] = {
    "single": SceneKind("single", "one object in one of the three areas (trial i uses area i % 3), as in the paper",
                        1, 1),
    "multi": SceneKind("multi", "2 to 6 objects spread over the front half without overlap", 2, MAX_OBJECTS),
}


def scene_kind(name: str) -> SceneKind:
    """The scene kind registered under ``name``; NotFoundError lists the kinds."""
    try:
        return SCENES[name]
    except KeyError:
        raise NotFoundError(f"unknown scene kind {name!r}; choose one of {', '.join(SCENES)}") from None
