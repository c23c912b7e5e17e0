"""A simulated human demonstration: a hand holds the object and turns it once in front of a camera.

As in the paper's recordings, the demonstrator holds the object in one grasp (``side``
or ``top``, see :mod:`sim.demonstrator.hand_grasp`) about ``camera_distance_m`` in front of a static
RGB-D camera at the same height and turns hand and object once around a vertical axis
through the object (with a little wobble and tremor). The hold is kinematic: hand and
object move rigidly together. Every frame is rendered with TinyRenderer (depth noise on
by default) and written as a SPEC demonstration folder with ground truth in ``gt/``.

World frame: z up; the camera sits at (0, 0, camera_height_m) looking along +x.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from demograsp.errors import InputError
from demograsp.geometry import rotation_about, translation
from demograsp.progress import NullProgress, Progress
from sim.config import SimConfig

__all__ = [
    "DemoConfig",
    "DemoSummary",
    "record_demo",
]


@dataclass
class DemoConfig:
    """Everything a recording depends on (all of it goes into meta.json).

    Attributes:
        object_name: object registry name (built-in or from ``object_dirs``).
        object_dirs: folders of ``<Name>/model.urdf`` objects.
        grasp: grasp kind, a key of ``sim.demonstrator.hand_grasp.GRASP_KINDS``.
        frames: frames of the whole turn (before ``fraction``).
        fraction: keep the first ``fraction`` of the sequence, 0 < fraction <= 1.
        seed: seeds the start angle, wobble phases, clutter and depth noise.
        clutter: a few random boxes 1.0-1.5 m behind the object.
        depth_noise: apply the sensor's depth-noise model.
        write_masks: also write the optional top-level mask/ (gt/mask/ is always written).
        camera_distance_m: camera to the turning axis.
        camera_height_m: camera (and object) height above the floor.
        image_scale: fraction of the HSR camera's 640x480 (smaller for quick tests).
        wobble_deg: amplitude of the tilt of the turning axis.
        notes: free text for meta.json.
    """

    object_name: str = "mug"
    object_dirs: list[Path] = field(default_factory=list)
    grasp: str = "side"
    frames: int = 120
    fraction: float = 1.0
    seed: int = 0
    clutter: bool = False
    depth_noise: bool = True
    write_masks: bool = False
    camera_distance_m: float = 0.5
    camera_height_m: float = 1.2
    image_scale: float = 1.0
    wobble_deg: float = 8.0
    notes: str = ""

    def validate(self, sim: SimConfig = SimConfig()) -> list[str]:
        """Check the values; returns warnings (unusual but accepted values).

        Raises:
            InputError: a value no recording can have.
        """
        from sim.demonstrator.hand_grasp import grasp_kind

        limits = sim.demonstrator
        lo, hi = limits.frames_allowed
        typical = limits.frames_typical
        if not isinstance(self.frames, int) or not lo <= self.frames <= hi:
            raise InputError(
                f"--frames {self.frames}: must be an integer from {lo} to {hi} "
                f"(the paper's demonstrations have {typical[0]}-{typical[1]})"
            )
        if not 0.0 < self.fraction <= 1.0:
            raise InputError(f"--fraction {self.fraction}: must be in (0, 1], the share of the turn to keep")
        sim.camera.check_image_scale(self.image_scale)
        d_lo, d_hi = limits.camera_distance_range_m
        if not d_lo <= self.camera_distance_m <= d_hi:
            raise InputError(f"camera distance {self.camera_distance_m} m: must be {d_lo}-{d_hi} m")
        grasp_kind(self.grasp)
        warnings = []
        if not typical[0] <= self.frames <= typical[1]:
            warnings.append(
                f"--frames {self.frames} is outside the paper's {typical[0]}-{typical[1]} frames per demonstration"
            )
        return warnings

    def frames_kept(self) -> int:
        """How many frames ``fraction`` keeps (at least one)."""
        return max(1, int(round(self.fraction * self.frames)))


@dataclass
class DemoSummary:
    """What a recording produced (printed, or as JSON with ``--json``)."""

    out_dir: str
    object_name: str
    grasp: str
    frames_total: int
    frames_written: int
    image_size: tuple[int, int]
    fingers_in_contact: list[str]
    min_hand_object_distance_m: float
    seconds: float
    seconds_per_frame: float
    seed: int
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def _camera_pose(height_m: float) -> np.ndarray:
    """T_world_camera of an optical frame at (0, 0, height) looking along +x, image up = world up."""
    T = np.eye(4)
    T[:3, 0] = (0.0, -1.0, 0.0)  # image right
    T[:3, 1] = (0.0, 0.0, -1.0)  # image down
    T[:3, 2] = (1.0, 0.0, 0.0)  # forward
    T[:3, 3] = (0.0, 0.0, height_m)
    return T


def _trajectory(config: DemoConfig, centre_object: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """T_world_object per frame: one turn about a vertical axis through the object centre."""
    pivot = np.array([config.camera_distance_m, 0.0, config.camera_height_m])
    yaw0 = rng.uniform(0.0, 2.0 * math.pi)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=4)
    wobble = math.radians(config.wobble_deg)
    poses = []
    for k in range(config.frames):
        t = k / config.frames
        theta = yaw0 + 2.0 * math.pi * t
        tremor = 0.004 * np.array(
            [
                math.sin(2 * math.pi * 3 * t + phase[2]),
                math.sin(2 * math.pi * 2 * t + phase[3]),
                math.sin(2 * math.pi * 5 * t + phase[0]),
            ]
        )
        tilt = rotation_about("x", wobble * math.sin(2 * math.pi * 2 * t + phase[0])) @ rotation_about(
            "y", 0.6 * wobble * math.sin(2 * math.pi * 3 * t + phase[1])
        )
        poses.append(translation(pivot + tremor) @ tilt @ rotation_about("z", theta) @ translation(-centre_object))
    return poses


def _add_clutter(client: int, config: DemoConfig, rng: np.random.Generator) -> list[int]:
    """Static boxes of random size and colour 1.0-1.5 m in front of the camera."""
    import pybullet as p

    bodies = []
    for _ in range(int(rng.integers(3, 7))):
        half = rng.uniform(0.04, 0.18, size=3)
        distance = rng.uniform(1.0, 1.5)
        position = [distance, rng.uniform(-0.55, 0.55) * distance, config.camera_height_m + rng.uniform(-0.4, 0.3)]
        colour = [*rng.uniform(0.15, 0.95, size=3), 1.0]
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=colour, physicsClientId=client)
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
        yaw = p.getQuaternionFromEuler([0.0, 0.0, rng.uniform(0, math.pi)])
        bodies.append(p.createMultiBody(0.0, collision, visual, position, yaw, physicsClientId=client))
    return bodies


def record_demo(
    config: DemoConfig,
    out_dir: Path,
    overwrite: bool = False,
    progress: Progress | None = None,
    sim: SimConfig = SimConfig(),
) -> DemoSummary:
    """Pose a grasp, turn hand and object once before the camera, write the demonstration folder.

    Raises:
        InputError: impossible settings or an unusable ``out_dir``.
        NotFoundError: unknown object.
        FormatError: the object's URDF or mesh cannot be read.
        UnreachableError: the hand cannot hold this object with this grasp kind.
    """
    import pybullet as p

    import demograsp
    from demograsp.camera import HSR_HEAD_INTRINSICS
    from demograsp.demo_folder import MASK_HAND, MASK_OBJECT, DemoFolderWriter
    from demograsp.hand import KEYPOINT_NAMES
    from sim.demonstrator.hand_body import HandBody
    from sim.demonstrator.hand_grasp import pose_grasp
    from sim.world.objects import load_object, object_mesh, resolve_object, set_object_pose
    from sim.world.render import render

    warnings = config.validate(sim)
    spec = resolve_object(config.object_name, config.object_dirs)
    mesh = object_mesh(spec)
    intrinsics = HSR_HEAD_INTRINSICS if config.image_scale == 1.0 else HSR_HEAD_INTRINSICS.scaled(config.image_scale)
    kept = config.frames_kept()
    writer = DemoFolderWriter(out_dir, intrinsics, overwrite=overwrite, write_masks=config.write_masks)
    progress = progress if progress is not None else NullProgress()
    rng = np.random.default_rng(config.seed)
    noise = sim.camera.noise.model_copy(update={"enabled": sim.camera.noise.enabled and config.depth_noise})
    client = p.connect(p.DIRECT)
    started = time.perf_counter()
    try:
        with writer:
            # The grasp is found with the object at the world origin, then both move together.
            object_id = load_object(client, spec, np.eye(4))
            hand = HandBody.load(client)
            grasp = pose_grasp(hand, object_id, np.asarray(mesh.vertices), config.grasp)
            if config.clutter:
                _add_clutter(client, config, rng)
            T_world_camera = _camera_pose(config.camera_height_m)
            T_camera_world = np.linalg.inv(T_world_camera)
            centre = (mesh.bounds[0] + mesh.bounds[1]) / 2.0
            poses = _trajectory(config, centre, rng)[:kept]
            keypoints_object = hand.keypoints_world()  # object frame == world frame at this point
            joint_names = hand.joint_names
            q = np.array([grasp.joint_positions[name] for name in joint_names])
            gt = {
                name: []
                for name in (
                    "T_world_object",
                    "T_camera_object",
                    "T_world_hand",
                    "T_camera_hand",
                    "keypoints_camera",
                    "keypoints_px",
                )
            }
            for T_world_object in poses:
                T_world_hand = T_world_object @ grasp.T_object_hand
                set_object_pose(client, object_id, T_world_object)
                hand.set_pose(T_world_hand)
                frame = render(client, T_world_camera, intrinsics, noise=noise, rng=rng)
                mask = np.zeros(frame.segmentation.shape, dtype=np.uint8)
                mask[frame.segmentation == hand.body_id] = MASK_HAND
                mask[frame.segmentation == object_id] = MASK_OBJECT
                writer.add_frame(frame.rgb, frame.depth_m, mask)
                kp_camera = hand.keypoints_world() @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
                gt["T_world_object"].append(T_world_object)
                gt["T_camera_object"].append(T_camera_world @ T_world_object)
                gt["T_world_hand"].append(T_world_hand)
                gt["T_camera_hand"].append(T_camera_world @ T_world_hand)
                gt["keypoints_camera"].append(kp_camera)
                gt["keypoints_px"].append(
                    np.stack(
                        [
                            intrinsics.fx * kp_camera[:, 0] / kp_camera[:, 2] + intrinsics.cx,
                            intrinsics.fy * kp_camera[:, 1] / kp_camera[:, 2] + intrinsics.cy,
                        ],
                        axis=1,
                    )
                )
                progress.update(1)
            arrays = {k: np.asarray(v, dtype=np.float64) for k, v in gt.items()}
            arrays["hand_joint_angles"] = np.tile(q, (len(poses), 1))
            arrays["T_world_camera"] = T_world_camera
            arrays["T_object_hand"] = grasp.T_object_hand
            arrays["keypoints_object"] = keypoints_object
            writer.write_gt(
                arrays,
                {
                    "object_name": spec.name,
                    "grasp": config.grasp,
                    "joint_names": joint_names,
                    "keypoint_names": list(KEYPOINT_NAMES),
                    "fingers_in_contact": grasp.fingers_in_contact,
                    "min_hand_object_distance_m": grasp.min_distance_m,
                    "mask_values": {"background": 0, "hand": MASK_HAND, "object": MASK_OBJECT},
                    "units": "metres, radians, pixels (u = column, v = row); poses 4x4 T_<to>_<from>",
                    "note": "simulation ground truth: for evaluation only, never read by the teacher",
                },
            )
            seconds = time.perf_counter() - started
            writer.commit(
                {
                    "object_name": spec.name,
                    "object_source": spec.source,
                    "grasp": config.grasp,
                    "camera": {
                        "name": "simulated HSR head RGB-D camera (Xtion class), TinyRenderer",
                        "width": intrinsics.width,
                        "height": intrinsics.height,
                        "distance_m": config.camera_distance_m,
                        "depth_noise": config.depth_noise,
                        "depth_unit": "millimetre (uint16 PNG), 0 = no reading",
                    },
                    "frames_total": config.frames,
                    "fraction": config.fraction,
                    "seed": config.seed,
                    "clutter": config.clutter,
                    "masks": config.write_masks,
                    "software": f"demograsp {demograsp.__version__}",
                    "notes": config.notes or f"simulated human demonstration: {config.grasp} grasp, one turn",
                }
            )
    finally:
        progress.close()
        p.disconnect(client)
    return DemoSummary(
        out_dir=str(out_dir),
        object_name=spec.name,
        grasp=config.grasp,
        frames_total=config.frames,
        frames_written=kept,
        image_size=(intrinsics.width, intrinsics.height),
        fingers_in_contact=list(grasp.fingers_in_contact),
        min_hand_object_distance_m=grasp.min_distance_m,
        seconds=round(seconds, 3),
        seconds_per_frame=round(seconds / kept, 4),
        seed=config.seed,
        warnings=warnings,
    )
