"""One simulated HSR world: physics client, table scene, robot, head camera.

This is the core of the sim process, free of transport: it produces scene frames in the
SPEC's terms (camera pose in the robot base frame) and executes grasp commands given in
the base frame. :mod:`sim.service` wraps it in zenoh.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from demograsp.camera import HSR_HEAD_INTRINSICS, CameraIntrinsics
from demograsp.errors import InputError
from demograsp.protocol import GraspCommand, GraspOutcome, SceneFrame
from sim.config import SimConfig

__all__ = ["WorldConfig", "SimWorld", "GO_POSE"]

# The HSR's travel ("go") pose: arm down beside the torso, hand turned away, so the head
# camera sees the table unobstructed (with all arm joints at 0 the raised arm hides ~17%
# of the image).
GO_POSE = {
    "arm_lift_joint": 0.0,
    "arm_flex_joint": 0.0,
    "arm_roll_joint": -1.5708,
    "wrist_flex_joint": -1.5708,
    "wrist_roll_joint": 0.0,
}


@dataclass
class WorldConfig:
    """What a world is made of (the tuning values are in :class:`sim.config.SimConfig`).

    Attributes:
        objects: object names (built-ins or folder objects); a scene holds all of them, or
            the subset a :meth:`SimWorld.reset` names.
        object_dirs: folders of ``<Name>/model.urdf`` objects to resolve names in.
        seed: scene seed; the n-th reset without an explicit seed uses ``seed + n``.
        area: table area for single-object scenes (None: cycle with the reset count).
        depth_noise: apply the structured-light depth noise model to camera frames.
        camera_id: id used in the SPEC zenoh keys.
        image_scale: render at this fraction of 640x480 (1.0 = the real sensor).
    """

    objects: Sequence[str] = ("mug",)
    object_dirs: Sequence = ()
    seed: int = 0
    area: int | None = None
    depth_noise: bool = True
    camera_id: str = "head"
    image_scale: float = 1.0


class SimWorld:
    """A table scene in front of the HSR, with the head camera pointed at the table.

    The one implementation of a trial's set-up (SPEC "Evaluation protocol"): every
    :meth:`reset` opens a fresh physics world, settles the seeded scene, and puts the
    robot at the origin in its travel pose looking at the table.

    Args:
        config: what the world holds.
        sim: every tuning value of the simulator.

    Raises:
        NotFoundError: an object name that no registry knows (before any world is opened).
        InputError: no objects, or a bad image scale.
    """

    def __init__(self, config: WorldConfig, sim: SimConfig = SimConfig()):
        from sim.world.objects import resolve_object

        if not config.objects:
            raise InputError("a world needs at least one object")
        sim.camera.check_image_scale(config.image_scale)
        self.config = config
        self.sim = sim
        self.specs = {name: resolve_object(name, config.object_dirs) for name in config.objects}
        self.client = -1
        self.scene = None
        self.robot = None
        self.resets = 0
        self.frames = 0
        self._rng = np.random.default_rng(config.seed)

    @classmethod
    def create(cls, config: WorldConfig, sim: SimConfig = SimConfig()) -> SimWorld:
        """A world with its first scene built (seed ``config.seed``)."""
        world = cls(config, sim)
        world.reset()
        return world

    def reset(self, seed: int | None = None, area: int | None = None, objects: Sequence[str] | None = None) -> None:
        """(Re)build the scene and put the robot at its start pose.

        Args:
            seed: the scene seed (None: ``config.seed`` plus the number of earlier resets).
            area: table area of a single-object scene (None: ``config.area``, else the
                trial area of the reset count).
            objects: the objects on the table this time, the first named ``objects`` of the
                config by default (all of them); each must be one of the config's.
        """
        from sim.robot.hsr import HSR
        from sim.world.scene import build_scene, create_world, trial_area

        names = list(self.config.objects if objects is None else objects)
        unknown = [n for n in names if n not in self.specs]
        if unknown:
            raise InputError(f"reset: {unknown} are not objects of this world ({list(self.specs)})")
        if seed is None:
            seed = self.config.seed + self.resets
        if area is None:
            area = self.config.area if self.config.area is not None else trial_area(self.resets, self.sim.table)
        self.close()
        self.client = create_world(physics=self.sim.physics)
        try:
            self.scene = build_scene(
                self.client,
                [self.specs[n] for n in names],
                seed=seed,
                area=area if len(names) == 1 else None,
                config=self.sim.scene,
                table=self.sim.table,
            )
            self.robot = HSR.load(self.client, config=self.sim.robot)
        except BaseException:
            self.close()
            raise
        self.robot.reset_joints(GO_POSE)
        cx, cy = self.sim.table.center_xy
        self.robot.point_head_at([cx - 0.15, cy, self.sim.table.top_z_m])
        self._rng = np.random.default_rng(seed)
        self.resets += 1

    def close(self) -> None:
        """Disconnect the physics world (a later :meth:`reset` opens a new one)."""
        import pybullet as p

        if self.client >= 0:
            p.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def T_world_base(self) -> np.ndarray:
        return self.robot.T_world_link("base_footprint")

    def snapshot(self, path, focus: str | None = None, px: int = 320) -> None:
        """A PNG of the scene from behind and above the robot's right shoulder, looking at ``focus`` (reports)."""
        from PIL import Image

        from demograsp.camera import CameraIntrinsics, look_at
        from sim.world.render import render

        cx, cy = self.sim.table.center_xy
        k = CameraIntrinsics.from_fov(px, px * 3 // 4, 50.0)
        name = focus or (self.scene.objects[0].name if self.scene.objects else None)
        target = self.scene.pose(name)[:3, 3] if name else (cx, cy, self.sim.table.top_z_m)
        T = look_at((-0.3, -0.9, 1.4), target)
        Image.fromarray(render(self.client, T, k).rgb).save(path)

    def intrinsics(self) -> CameraIntrinsics:
        """The head camera's model at this world's image scale."""
        scale = self.config.image_scale
        return HSR_HEAD_INTRINSICS if scale == 1.0 else HSR_HEAD_INTRINSICS.scaled(scale)

    def capture(self) -> SceneFrame:
        """Render the head camera: a :class:`~demograsp.protocol.SceneFrame` (depth in metres)."""
        from sim.world.render import render

        camera = self.sim.camera
        k = self.intrinsics()
        noise = camera.noise.model_copy(update={"enabled": camera.noise.enabled and self.config.depth_noise})
        T_world_camera = self.robot.T_world_camera()
        frame = render(
            self.client,
            T_world_camera,
            k,
            noise=noise,
            rng=self._rng,
            near_m=camera.near_m,
            far_m=camera.far_m,
            light_direction=camera.light_direction,
        )
        self.frames += 1
        return SceneFrame(
            frame_id=self.frames,
            camera_id=self.config.camera_id,
            rgb=frame.rgb,
            depth=frame.depth_m,
            intrinsics=k,
            T_base_camera=np.linalg.inv(self.T_world_base) @ T_world_camera,
            depth_unit="m",
        )

    def execute(
        self, command: GraspCommand, between_attempts=None, budget_s: float | None = None, on_closed=None
    ) -> GraspOutcome:
        """Execute a :class:`~demograsp.protocol.GraspCommand` (poses in the base frame).

        ``between_attempts`` is called after each planning attempt and ``budget_s`` bounds the
        planning time, ``on_closed`` runs once the fingers closed (see :func:`sim.robot.grasping.execute_grasp`).
        """
        from sim.robot.grasping import GraspCandidate, execute_grasp

        names = [o.name for o in self.scene.objects]
        if command.target not in names:
            raise InputError(f"grasp command: target {command.target!r} is not in the scene (objects: {names})")
        T_world_base = self.T_world_base
        candidates = [
            GraspCandidate(T_world_base @ T, float(w), label=f"candidate {i}")
            for i, (T, w) in enumerate(zip(command.T_base_palm, command.opening_m))
        ]
        t0 = time.perf_counter()
        result = execute_grasp(
            self.scene,
            self.robot,
            command.target,
            candidates,
            self.sim.grasping,
            self.sim.ik,
            between_attempts=between_attempts,
            budget_s=budget_s,
            on_closed=on_closed,
        )
        timings = {k: float(v) for k, v in dict(result.timings_s).items()}
        timings.setdefault("total", time.perf_counter() - t0)
        return GraspOutcome(
            command.command_id,
            bool(result.success),
            str(result.reason),
            int(result.planning_attempts),
            timings,
            result.detail,
        )
