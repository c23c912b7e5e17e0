"""The demonstrator's stage: a hand holding one object before a static camera, with light and background.

Used by the recording of a demonstration (:mod:`sim.demonstrator.recorder`: one turn of the
object) and by the training-data generator (:mod:`sim.commands.training_data`: a few free
poses per training shape). The hand's size, colours, the light and the background come from
an :class:`~sim.demonstrator.appearance.Appearance`; the grasp is found with the object at
the world origin, then hand and object move together (a rigid, kinematic hold).

World frame: z up; the camera sits at (0, 0, camera_height_m) looking along +x.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demograsp.camera import CameraIntrinsics
from sim.config import AppearanceConfig
from sim.demonstrator.appearance import Appearance
from sim.world.render import DepthNoise, RGBDFrame
from sim.world.spec import ObjectSpec

__all__ = ["ObjectLook", "HeldObjectStage", "camera_pose"]


def camera_pose(height_m: float) -> np.ndarray:
    """T_world_camera of an optical frame at (0, 0, height) looking along +x, image up = world up."""
    T = np.eye(4)
    T[:3, 0] = (0.0, -1.0, 0.0)  # image right
    T[:3, 1] = (0.0, 0.0, -1.0)  # image down
    T[:3, 2] = (1.0, 0.0, 0.0)  # forward
    T[:3, 3] = (0.0, 0.0, height_m)
    return T


@dataclass(frozen=True)
class ObjectLook:
    """A repaint of the object (training data): a colour, or a texture image (uint8 RGB) over it."""

    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    texture: np.ndarray | None = None
    texture_name: str = ""


class HeldObjectStage:
    """A PyBullet world with the object held in a posed grasp; use as a context manager.

    Args:
        spec: the object.
        grasp: grasp kind name.
        appearance: hand, light and background.
        camera_height_m: the camera's (and object's) height.
        intrinsics: the camera.
        noise: depth-noise model (None = exact depth).
        config: the appearance ranges (backgrounds use them).
        look: repaint the object (None: its own colours).

    Raises (on entering):
        FormatError: the object's URDF or mesh cannot be read.
        UnreachableError: the hand cannot hold this object with this grasp kind.
    """

    def __init__(
        self,
        spec: ObjectSpec,
        grasp: str,
        appearance: Appearance,
        camera_height_m: float,
        intrinsics: CameraIntrinsics,
        noise: DepthNoise | None,
        config: AppearanceConfig = AppearanceConfig(),
        look: ObjectLook | None = None,
    ):
        self.spec = spec
        self.grasp_kind = grasp
        self.appearance = appearance
        self.intrinsics = intrinsics
        self.noise = noise
        self.config = config
        self.look = look
        self.T_world_camera = camera_pose(camera_height_m)
        self.client: int | None = None
        self._tmp: Path | None = None

    def __enter__(self) -> HeldObjectStage:
        import pybullet as p

        from sim.demonstrator.background import build_background
        from sim.demonstrator.hand_body import HandBody
        from sim.demonstrator.hand_grasp import pose_grasp
        from sim.world.objects import load_object, object_mesh

        self.client = p.connect(p.DIRECT)
        try:
            self._tmp = Path(tempfile.mkdtemp(prefix="demograsp_stage_"))
            self.mesh = object_mesh(self.spec)
            self.object_id = load_object(self.client, self.spec, np.eye(4))
            self._repaint()
            a = self.appearance
            self.hand = HandBody.load(self.client, a.hand_geometry(), rgba=a.skin_rgba, forearm_rgba=a.sleeve_rgba)
            self.grasp = pose_grasp(self.hand, self.object_id, np.asarray(self.mesh.vertices), self.grasp_kind)
            # the object frame is the world frame while the grasp is posed
            self.keypoints_object = self.hand.keypoints_world()
            height = float(self.T_world_camera[2, 3])
            self.background = build_background(
                self.client, a.background, a.background_seed, self.config, height, self._tmp
            )
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        import pybullet as p

        if self.client is not None:
            p.disconnect(self.client)
            self.client = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def _repaint(self) -> None:
        import pybullet as p

        if self.look is None:
            return
        kwargs = {"rgbaColor": list(self.look.rgba)}
        if self.look.texture is not None:
            from sim.demonstrator.textures import load_texture

            kwargs["textureUniqueId"] = load_texture(self.client, self.look.texture, self._tmp, "object")
        p.changeVisualShape(self.object_id, -1, physicsClientId=self.client, **kwargs)

    @property
    def T_camera_world(self) -> np.ndarray:
        return np.linalg.inv(self.T_world_camera)

    def place(self, T_world_object: np.ndarray) -> np.ndarray:
        """Move object and hand together; returns T_world_hand."""
        from sim.world.objects import set_object_pose

        T_world_hand = np.asarray(T_world_object) @ self.grasp.T_object_hand
        set_object_pose(self.client, self.object_id, T_world_object)
        self.hand.set_pose(T_world_hand)
        return T_world_hand

    def render(self, rng: np.random.Generator, light: dict | None = None) -> tuple[RGBDFrame, np.ndarray]:
        """Render the current pose; returns the frame and its mask (0 background, 1 hand, 2 object).

        ``light`` (keyword arguments of :func:`sim.world.render.render`) replaces the appearance's light.
        """
        from demograsp.demo_folder import MASK_HAND, MASK_OBJECT
        from sim.world.render import render

        light = light if light is not None else self.appearance.light()
        frame = render(self.client, self.T_world_camera, self.intrinsics, noise=self.noise, rng=rng, **light)
        mask = np.zeros(frame.segmentation.shape, dtype=np.uint8)
        mask[frame.segmentation == self.hand.body_id] = MASK_HAND
        mask[frame.segmentation == self.object_id] = MASK_OBJECT
        return frame, mask
