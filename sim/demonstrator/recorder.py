"""A simulated human demonstration: a hand holds the object and turns it once in front of a camera.

As in the paper's recordings, the demonstrator holds the object in one grasp (``side``
or ``top``, see :mod:`sim.demonstrator.hand_grasp`) about ``camera_distance_m`` in front of a static
RGB-D camera at the same height and turns hand and object once around a vertical axis
through the object (with a little wobble and tremor). The hold is kinematic: hand and
object move rigidly together (:class:`sim.demonstrator.stage.HeldObjectStage`). The hand's
size and colours, the light and the background are drawn from the seed unless fixed
(:mod:`sim.demonstrator.appearance`). Every frame is rendered with TinyRenderer (depth
noise on by default) and written as a SPEC demonstration folder with ground truth in
``gt/`` (which records the appearance; meta.json does not).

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
from sim.demonstrator.appearance import AppearanceChoice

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
        seed: seeds the start angle, wobble phases, depth noise and (in a sub-stream) the appearance.
        clutter: shorthand for ``appearance.background = "clutter"`` (random boxes behind the object).
        appearance: what of the hand, light and background is fixed (the rest is drawn from ``seed``).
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
    appearance: AppearanceChoice = field(default_factory=AppearanceChoice)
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
        self.appearance_choice().validate(limits.appearance)
        warnings = []
        if not typical[0] <= self.frames <= typical[1]:
            warnings.append(
                f"--frames {self.frames} is outside the paper's {typical[0]}-{typical[1]} frames per demonstration"
            )
        return warnings

    def appearance_choice(self) -> AppearanceChoice:
        """The appearance choice with ``clutter`` folded in.

        Raises:
            InputError: ``clutter`` together with another background.
        """
        from dataclasses import replace

        if not self.clutter:
            return self.appearance
        if self.appearance.background not in (None, "clutter"):
            raise InputError(f"--clutter and --background {self.appearance.background}: choose one background")
        return replace(self.appearance, background="clutter")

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
    import demograsp
    from demograsp.camera import HSR_HEAD_INTRINSICS
    from demograsp.demo_folder import MASK_HAND, MASK_OBJECT, DemoFolderWriter
    from demograsp.hand import KEYPOINT_NAMES
    from sim.demonstrator.appearance import draw_appearance
    from sim.demonstrator.stage import HeldObjectStage
    from sim.world.objects import resolve_object

    warnings = config.validate(sim)
    spec = resolve_object(config.object_name, config.object_dirs)
    appearance = draw_appearance(
        config.seed, config.appearance_choice(), sim.demonstrator.appearance, sim.camera.light_direction
    )
    intrinsics = HSR_HEAD_INTRINSICS if config.image_scale == 1.0 else HSR_HEAD_INTRINSICS.scaled(config.image_scale)
    kept = config.frames_kept()
    writer = DemoFolderWriter(out_dir, intrinsics, overwrite=overwrite, write_masks=config.write_masks)
    progress = progress if progress is not None else NullProgress()
    rng = np.random.default_rng(config.seed)
    noise = sim.camera.noise.model_copy(update={"enabled": sim.camera.noise.enabled and config.depth_noise})
    stage = HeldObjectStage(
        spec, config.grasp, appearance, config.camera_height_m, intrinsics, noise, sim.demonstrator.appearance
    )
    started = time.perf_counter()
    try:
        with writer, stage:
            grasp = stage.grasp
            T_world_camera = stage.T_world_camera
            T_camera_world = stage.T_camera_world
            centre = (stage.mesh.bounds[0] + stage.mesh.bounds[1]) / 2.0
            poses = _trajectory(config, centre, rng)[:kept]
            joint_names = stage.hand.joint_names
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
                T_world_hand = stage.place(T_world_object)
                frame, mask = stage.render(rng)
                writer.add_frame(frame.rgb, frame.depth_m, mask)
                kp_camera = stage.hand.keypoints_world() @ T_camera_world[:3, :3].T + T_camera_world[:3, 3]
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
            arrays["keypoints_object"] = stage.keypoints_object
            writer.write_gt(
                arrays,
                {
                    "object_name": spec.name,
                    "grasp": config.grasp,
                    "joint_names": joint_names,
                    "keypoint_names": list(KEYPOINT_NAMES),
                    "fingers_in_contact": grasp.fingers_in_contact,
                    "min_hand_object_distance_m": grasp.min_distance_m,
                    "appearance": {**appearance.to_dict(), "background_built": stage.background},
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
                    "masks": config.write_masks,
                    "software": f"demograsp {demograsp.__version__}",
                    "notes": config.notes or f"simulated human demonstration: {config.grasp} grasp, one turn",
                }
            )
    finally:
        progress.close()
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
