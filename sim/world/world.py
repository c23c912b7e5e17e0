"""One simulated HSR world: physics client, table scene, robot, head camera.

This is the core of the sim process, free of transport: it produces scene frames in the
SPEC's terms (camera pose in the robot base frame) and executes grasp commands given in
the base frame. :mod:`sim.service` wraps it in zenoh.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["WorldConfig", "SimWorld", "GO_POSE"]

# The HSR's travel ("go") pose: arm down beside the torso, hand turned away, so the head
# camera sees the table unobstructed (with all arm joints at 0 the raised arm hides ~17%
# of the image).
GO_POSE = {"arm_lift_joint": 0.0, "arm_flex_joint": 0.0, "arm_roll_joint": -1.5708,
           "wrist_flex_joint": -1.5708, "wrist_roll_joint": 0.0}


@dataclass
class WorldConfig:
    """What a world is made of.

    Attributes:
        objects: object names (built-ins or folder objects).
        object_dirs: folders of ``<Name>/model.urdf`` objects to resolve names in.
        seed: scene seed; the n-th reset uses ``seed + n``.
        area: table area 0-2 for single-object scenes (None: cycle with the reset count).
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


@dataclass
class SimWorld:
    """A table scene in front of the HSR, with the head camera pointed at the table."""

    config: WorldConfig
    client: int = -1
    scene: object = None
    robot: object = None
    resets: int = 0
    frames: int = 0
    _rng: np.random.Generator = field(default_factory=np.random.default_rng)

    @classmethod
    def create(cls, config: WorldConfig) -> "SimWorld":
        from sim.world.objects import resolve_object

        specs = [resolve_object(name, config.object_dirs) for name in config.objects]
        world = cls(config)
        world._specs = specs
        world.reset()
        return world

    def reset(self) -> None:
        """(Re)build the scene with the next seed and put the robot at its start pose."""
        import pybullet as p

        from sim.robot.hsr import HSR
        from sim.world.scene import TABLE_CENTER_XY, TABLE_TOP_Z, build_scene, create_world

        if self.client >= 0:
            p.disconnect(self.client)
        seed = self.config.seed + self.resets
        area = self.config.area if self.config.area is not None else self.resets % 3
        self.client = create_world()
        self.scene = build_scene(self.client, self._specs, seed=seed,
                                 area=area if len(self._specs) == 1 else None)
        self.robot = HSR.load(self.client)
        self.robot.reset_joints(GO_POSE)
        self.robot.point_head_at([TABLE_CENTER_XY[0] - 0.15, TABLE_CENTER_XY[1], TABLE_TOP_Z])
        self._rng = np.random.default_rng(seed)
        self.resets += 1

    def close(self) -> None:
        import pybullet as p

        if self.client >= 0:
            p.disconnect(self.client)
            self.client = -1

    @property
    def T_world_base(self) -> np.ndarray:
        return self.robot.T_world_link("base_footprint")

    def capture(self):
        """Render the head camera: a :class:`~demograsp.protocol.SceneFrame` (depth in metres)."""
        from demograsp.protocol import SceneFrame
        from demograsp.camera import HSR_HEAD_INTRINSICS
        from sim.world.render import DepthNoise, render

        k = HSR_HEAD_INTRINSICS if self.config.image_scale == 1.0 else HSR_HEAD_INTRINSICS.scaled(
            self.config.image_scale)
        noise = DepthNoise(enabled=self.config.depth_noise)
        T_world_camera = self.robot.T_world_camera()
        frame = render(self.client, T_world_camera, k, noise=noise, rng=self._rng)
        self.frames += 1
        return SceneFrame(frame_id=self.frames, camera_id=self.config.camera_id, rgb=frame.rgb,
                          depth=frame.depth_m, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy,
                          T_base_camera=np.linalg.inv(self.T_world_base) @ T_world_camera, depth_unit="m")

    def execute(self, command):
        """Execute a :class:`~demograsp.protocol.GraspCommand` (poses in the base frame)."""
        from demograsp.errors import InputError
        from demograsp.protocol import GraspOutcome
        from sim.robot.grasping import GraspCandidate, execute_grasp

        names = [o.name for o in self.scene.objects]
        if command.target not in names:
            raise InputError(f"grasp command: target {command.target!r} is not in the scene (objects: {names})")
        T_world_base = self.T_world_base
        candidates = [GraspCandidate(T_world_base @ T, float(w), label=f"candidate {i}")
                      for i, (T, w) in enumerate(zip(command.T_base_palm, command.opening_m))]
        t0 = time.perf_counter()
        result = execute_grasp(self.scene, self.robot, command.target, candidates)
        timings = {k: float(v) for k, v in dict(result.timings_s).items()}
        timings.setdefault("total", time.perf_counter() - t0)
        return GraspOutcome(command.command_id, bool(result.success), str(result.reason),
                            int(result.planning_attempts), timings)
