"""The simulator's typed config: every tuning value of sim/, in sections, in one place.

``demograsp config dump sim`` prints the defaults; ``--config FILE`` (or
``$DEMOGRASP_CONFIG``) overrides any of them, e.g. a TOML file with ``[sim.grasping]
hold_s = 5.0``. Code takes the section it needs as an argument defaulting to the
section's defaults; the world (:class:`sim.world.world.SimWorld`) holds one whole
:class:`SimConfig` and hands the sections down.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from demograsp.config import Section
from demograsp.hsr.ik import IKConfig
from sim.evaluation.baseline import BaselineConfig
from sim.world.render import DepthNoise

__all__ = [
    "PhysicsConfig",
    "TableConfig",
    "SceneConfig",
    "DepthNoise",
    "CameraConfig",
    "RobotConfig",
    "GraspingConfig",
    "OracleConfig",
    "AppearanceConfig",
    "TrainingDataConfig",
    "DemonstratorConfig",
    "ServiceConfig",
    "SimConfig",
    "IKConfig",
    "BaselineConfig",
]


class PhysicsConfig(Section):
    """The PyBullet world.

    Attributes:
        time_step_s: the physics step; every duration in the sim is simulated seconds,
            converted to steps with this (so changing it keeps durations).
        gravity_m_s2: along world z.
        solver_iterations: the stiff, geared finger chain needs more than PyBullet's 50,
            or a pinched object levers the pads open.
    """

    time_step_s: float = Field(1.0 / 240.0, gt=0, le=0.05)
    gravity_m_s2: float = -9.81
    solver_iterations: int = Field(200, ge=10)


class TableConfig(Section):
    """The evaluation table 1 m in front of the robot (SPEC "Evaluation protocol").

    Attributes:
        top_z_m: height of the table top.
        x_m, y_m: extent in the world frame (the robot's base starts at the origin facing +x).
        friction: lateral friction of the top.
        area_count: the front half is split along y into this many equal areas, cycled over trials.
        area_margin_m: kept free along the table's edges so objects stay reachable.
    """

    top_z_m: float = 0.45
    x_m: tuple[float, float] = (0.7, 1.3)
    y_m: tuple[float, float] = (-0.5, 0.5)
    friction: float = 0.8
    area_count: int = Field(3, ge=1)
    area_margin_m: float = Field(0.08, ge=0)

    @property
    def center_xy(self) -> tuple[float, float]:
        return ((self.x_m[0] + self.x_m[1]) / 2, (self.y_m[0] + self.y_m[1]) / 2)


class SceneConfig(Section):
    """How objects are placed and settled.

    Attributes:
        max_objects: objects a scene may hold at once.
        drop_gap_m: collision bottom above the table top when released.
        penetration_limit_m: deeper interpenetration makes a settled scene unusable.
        still_linear_m_s, still_angular_rad_s: an object this slow counts as settled.
        settle_s: simulated time allowed for settling.
        placement_attempts: redraws before a scene is given up.
    """

    max_objects: int = Field(6, ge=1)
    drop_gap_m: float = 0.003
    penetration_limit_m: float = 0.002
    still_linear_m_s: float = 0.005
    still_angular_rad_s: float = 0.05
    settle_s: float = Field(1.0, ge=0)
    placement_attempts: int = Field(5, ge=1)


class CameraConfig(Section):
    """Rendering of camera frames.

    Attributes:
        image_scale_range: allowed fractions of the HSR camera's 640x480.
        near_m, far_m: clipping planes of the renderer.
        light_direction: TinyRenderer's light (world frame).
        noise: the depth-noise model.
    """

    image_scale_range: tuple[float, float] = (0.05, 2.0)
    near_m: float = 0.05
    far_m: float = 5.0
    light_direction: tuple[float, float, float] = (0.4, -0.3, 1.0)
    noise: DepthNoise = DepthNoise()

    def check_image_scale(self, scale: float, flag: str = "--image-scale") -> float:
        from demograsp.errors import InputError

        lo, hi = self.image_scale_range
        if not lo <= scale <= hi:
            raise InputError(f"{flag} {scale}: must be between {lo} and {hi}")
        return scale


class RobotConfig(Section):
    """The simulated HSR body.

    Attributes:
        pad_lateral_friction: fingertip pads; with PyBullet's product rule an object of
            friction 0.5..1 sees 1..2, enough to hold about 1 kg.
        pad_spinning_friction: of the pads.
        grip_torque_nm: per finger joint while closing (about 25 N at the pads).
        closed_target_m: opening targeted when closing: past zero, so the position error
            keeps squeezing the object.
        position_gain: of PyBullet's position control.
        gear_force_n: strength of the gear that keeps both fingers symmetric.
    """

    pad_lateral_friction: float = 2.0
    pad_spinning_friction: float = 0.01
    grip_torque_nm: float = Field(3.0, gt=0)
    closed_target_m: float = -0.03
    position_gain: float = 0.3
    gear_force_n: float = 100.0


class GraspingConfig(Section):
    """Planning and executing one grasp (durations in simulated seconds).

    Attributes:
        pre_grasp_distance_m: the pre-grasp pose sits this far back along the approach axis.
        lift_m, min_lift_m: how far the object is lifted (at least min when the arm lift ends).
        hold_s: held still this long for a success (the paper: 3 s).
        clear_margin_m: the object's lowest point must be this far above the table top.
        max_slip_m: the object may not slide further than this in the hand while held.
        approach_speed_m_s, lift_speed_m_s: of the straight approach and lift.
        close_s, settle_s: time to close the fingers, and to settle after each move.
        clearance_m: kept from the table and other objects by the planned motion.
        path_step_m: spacing of the collision checks along the approach.
        max_planning_s: wall-clock budget for planning the candidates of one command;
            candidates left when it runs out are not planned (reason "unreachable").
        fingertip_table_touch_m: the fingertip pads may touch the table this deep in the
            planned poses and motions (so thin, flat objects can be pinched along the table
            top); palm, wrist and the rest of the arm keep ``clearance_m``. 0 forbids it.
    """

    pre_grasp_distance_m: float = 0.1
    lift_m: float = 0.12
    min_lift_m: float = 0.06
    hold_s: float = Field(3.0, ge=0)
    clear_margin_m: float = 0.02
    max_slip_m: float = 0.03
    approach_speed_m_s: float = Field(0.1, gt=0)
    lift_speed_m_s: float = Field(0.1, gt=0)
    close_s: float = 1.2
    settle_s: float = 0.25
    clearance_m: float = 0.003
    path_step_m: float = Field(0.01, gt=0)
    max_planning_s: float = Field(20.0, gt=0)
    fingertip_table_touch_m: float = Field(0.003, ge=0, le=0.01)


class OracleConfig(Section):
    """Grasps from the true pose and mesh (tests and benchmarks only).

    Attributes:
        tip_table_clearance_m: fingertip frames kept this far above the table (the pads reach
            about 2 mm past them: a smaller value lets the pads run along the table top, for
            flat objects; the planner allows that contact, ``GraspingConfig.fingertip_table_touch_m``).
        palm_object_clearance_m: palm kept off the object.
        band_m: half-height of the slice whose width is measured.
        surface_samples: points sampled on the collision mesh.
        slab_m: half-width of the slab across the middle where the pinch width is measured.
        tilts_deg: tilts from vertical of the top-down fallbacks.
        min_tilt_lever: tilt only when the closing axis is this far from pointing at the robot.
    """

    tip_table_clearance_m: float = 0.002
    palm_object_clearance_m: float = 0.008
    band_m: float = 0.01
    surface_samples: int = Field(6000, ge=100)
    slab_m: float = 0.015
    tilts_deg: tuple[float, ...] = (20.0, 35.0)
    min_tilt_lever: float = 0.3


class AppearanceConfig(Section):
    """How a demonstration looks: the ranges its hand, light and background are drawn from.

    Attributes:
        hand_length_m: drawn hand lengths (wrist to middle fingertip).
        hand_length_allowed_m: accepted ``--hand-length``.
        finger_length: per-finger length factors (finger proportions) are drawn from this range.
        skin_palette: skin colours from the lightest (tone 0) to the darkest (tone 1); a tone
            between two entries mixes them.
        sleeve_probability: share of demonstrations with a sleeve (else a bare forearm).
        light_elevation_deg: of the drawn light direction above the horizon (azimuth uniform).
        light_ambient, light_diffuse, light_specular: TinyRenderer coefficient ranges.
        light_tint: each channel of the light colour is 1 minus up to this much.
        shadow_probability: share of demonstrations rendered with shadows.
        background_weights: relative odds of the drawn background kinds.
        wall_distance_m: camera to the wall (plain or textured).
        wall_yaw_deg: the wall is turned up to this much about the vertical.
        table_edge_distance_m: camera to the near edge of a textured table.
        table_drop_m: the table top lies this far below the camera.
        clutter_count: boxes of a cluttered background (lowest, highest + 1).
        clutter_distance_m: camera to the clutter boxes.
    """

    hand_length_m: tuple[float, float] = (0.16, 0.21)
    hand_length_allowed_m: tuple[float, float] = (0.12, 0.26)
    finger_length: tuple[float, float] = (0.9, 1.1)
    skin_palette: tuple[tuple[float, float, float], ...] = (
        (0.97, 0.84, 0.75),
        (0.92, 0.74, 0.62),
        (0.87, 0.66, 0.53),
        (0.76, 0.54, 0.39),
        (0.60, 0.40, 0.27),
        (0.42, 0.27, 0.18),
        (0.27, 0.17, 0.11),
    )
    sleeve_probability: float = Field(0.7, ge=0, le=1)
    light_elevation_deg: tuple[float, float] = (10.0, 85.0)
    light_ambient: tuple[float, float] = (0.3, 0.75)
    light_diffuse: tuple[float, float] = (0.15, 0.7)
    light_specular: tuple[float, float] = (0.0, 0.35)
    light_tint: float = Field(0.2, ge=0, le=1)
    shadow_probability: float = Field(0.3, ge=0, le=1)
    background_weights: dict[str, float] = {"plain": 1.0, "clutter": 1.0, "textured": 1.0}
    wall_distance_m: tuple[float, float] = (1.0, 2.5)
    wall_yaw_deg: float = 20.0
    table_edge_distance_m: tuple[float, float] = (0.85, 1.3)
    table_drop_m: tuple[float, float] = (0.15, 0.4)
    clutter_count: tuple[int, int] = (3, 7)
    clutter_distance_m: tuple[float, float] = (1.0, 1.5)

    @model_validator(mode="after")
    def _known_backgrounds(self):
        from sim.demonstrator.looks import BACKGROUND_KINDS

        unknown = sorted(set(self.background_weights) - set(BACKGROUND_KINDS))
        if unknown or not any(w > 0 for w in self.background_weights.values()):
            raise ValueError(f"background_weights: kinds are {BACKGROUND_KINDS}, one weight > 0 ({unknown} unknown)")
        return self


class TrainingDataConfig(Section):
    """Training images for the learned parts (``demograsp sim make-training-data``).

    Attributes:
        frames_per_shape: frames rendered per posed grasp (each in a free pose, with its own light).
        camera_height_m: of the camera (at the origin, looking along +x like the recorder's).
        camera_distance_m: camera to the held object.
        offset_fraction: the object is off the optical axis by up to this share of its distance
            (sideways; two thirds of it up or down).
        tilt_deg: the hand tilts the object up to this much (plus any yaw).
        texture_probability: share of textured primitives (the random URDFs have no texture coordinates).
        skin_object_probability: share of objects coloured like skin (half of them like the hand
            holding them), so that colour alone never tells hand from object: without them the
            segmenter took yellow, red and brown evaluation objects (duck, soup can) for the hand.
        skin_object_jitter: each channel of a skin-coloured object is moved by up to this much.
        attempts: shapes tried for one sample before it is given up (a shape may not be graspable).
        primitives_per_kind: generated boxes, cylinders, spheres and capsules in the split.
        size_range_m: longest side of the training shapes.
        validation_share: shapes held out for validation.
        background_weights: odds of the background kinds in training images (also the empty one).
    """

    frames_per_shape: int = Field(6, ge=1)
    camera_height_m: float = 1.2
    camera_distance_m: tuple[float, float] = (0.35, 0.7)
    offset_fraction: float = Field(0.15, ge=0)
    tilt_deg: float = Field(30.0, ge=0)
    texture_probability: float = Field(0.4, ge=0, le=1)
    skin_object_probability: float = Field(0.25, ge=0, le=1)
    skin_object_jitter: float = Field(0.06, ge=0, le=0.5)
    attempts: int = Field(5, ge=1)
    primitives_per_kind: int = Field(50, ge=0)
    size_range_m: tuple[float, float] = (0.05, 0.20)
    validation_share: float = Field(0.1, gt=0, lt=1)
    background_weights: dict[str, float] = {"plain": 1.0, "clutter": 1.0, "textured": 1.0, "none": 0.25}


class DemonstratorConfig(Section):
    """Simulated human demonstrations.

    Attributes:
        frames_typical: the paper's demonstrations have this many frames (outside: a warning).
        frames_allowed: accepted range of ``--frames``.
        camera_distance_range_m: accepted camera-to-object distances.
        appearance: what the hand, light and background are drawn from.
        training: training images of held training shapes.
    """

    frames_typical: tuple[int, int] = (100, 400)
    frames_allowed: tuple[int, int] = (2, 2000)
    camera_distance_range_m: tuple[float, float] = (0.25, 2.0)
    appearance: AppearanceConfig = AppearanceConfig()
    training: TrainingDataConfig = TrainingDataConfig()


class ServiceConfig(Section):
    """``demograsp sim serve``.

    Attributes:
        rate_hz: frames published per second at most (rendering takes ~0.16 s a frame).
        max_rate_hz: the highest rate accepted.
        reset_after_grasp: rebuild the scene (next seed) after every executed grasp.
    """

    rate_hz: float = Field(2.0, gt=0)
    max_rate_hz: float = 30.0
    reset_after_grasp: bool = True

    @model_validator(mode="after")
    def _rate_in_range(self):
        if self.rate_hz > self.max_rate_hz:
            raise ValueError(f"rate_hz {self.rate_hz} exceeds max_rate_hz {self.max_rate_hz}")
        return self


class SimConfig(Section):
    """Every section of the simulator's config."""

    physics: PhysicsConfig = PhysicsConfig()
    table: TableConfig = TableConfig()
    scene: SceneConfig = SceneConfig()
    camera: CameraConfig = CameraConfig()
    robot: RobotConfig = RobotConfig()
    ik: IKConfig = IKConfig()
    grasping: GraspingConfig = GraspingConfig()
    oracle: OracleConfig = OracleConfig()
    baseline: BaselineConfig = BaselineConfig()
    demonstrator: DemonstratorConfig = DemonstratorConfig()
    service: ServiceConfig = ServiceConfig()
