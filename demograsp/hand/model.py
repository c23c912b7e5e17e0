"""An articulated adult human right hand (with forearm): dimensions, joints, keypoints, kinematics.

Shared by the demonstrator (which renders it in PyBullet, ``sim.demonstrator.hand_body``)
and the teacher (which fits it to a demonstration). Pure model: no simulator.

Hand frame (the base link, "palm"): origin at the wrist joint centre, x distal (from the
wrist towards the middle finger's knuckle), y radial (towards the thumb), z dorsal (out
of the back of the hand), so the palm faces -z. Lengths in metres, angles in radians.

Each long finger has four revolute joints (MCP abduction about z, MCP flexion, PIP, DIP,
all flexion about y, positive = curl towards the palm); the thumb has CMC abduction and
flexion, MCP and IP; two wrist joints carry the forearm. 22 joints in all. Segment
lengths follow the hand-length ratios of Buchholz, Armstrong & Goldstein (1992) for a
hand 0.19 m long; palm 0.09 m long and 0.085 m wide. :meth:`HandGeometry.scaled` makes
other hands (overall scale and per-finger length factors).

The 21 keypoints follow the MANO / OpenPose order: 0 wrist, then per finger (thumb,
index, middle, ring, little) four points from the base: MCP, PIP, DIP, tip (thumb: CMC,
MCP, IP, tip). Each is the origin of a link frame of the URDF (:mod:`demograsp.hand.urdf`),
so :func:`forward_kinematics` here and PyBullet's agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from demograsp.geometry import axis_angle_matrix, origin_matrix, translation

__all__ = [
    "FingerGeometry",
    "HandGeometry",
    "ADULT_HAND",
    "FINGER_NAMES",
    "KEYPOINT_NAMES",
    "SKIN_RGBA",
    "WRIST_JOINTS",
    "joint_names",
    "joint_limits",
    "keypoint_links",
    "link_poses",
    "forward_kinematics",
    "hand_length_m",
]

SKIN_RGBA = (0.87, 0.66, 0.53, 1.0)
FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
_POINT_NAMES = {"thumb": ("cmc", "mcp", "ip", "tip")}
KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}_{point}" for finger in FINGER_NAMES for point in _POINT_NAMES.get(finger, ("mcp", "pip", "dip", "tip"))
)


@dataclass(frozen=True)
class FingerGeometry:
    """One finger: where its first joint sits on the palm and its three segments.

    Attributes:
        name: one of FINGER_NAMES.
        base_xyz_m: first joint centre (MCP; thumb: CMC) in the hand frame.
        base_rpy: orientation of the finger's rest frame in the hand frame (x along the
            finger, y the flexion axis, z its dorsal side).
        lengths_m: joint-to-joint lengths of the three segments (the last to the tip).
        radii_m: capsule radius of each segment.
        joint_names: the four revolute joints, proximal first.
        limits: (lower, upper) of each joint.
    """

    name: str
    base_xyz_m: tuple[float, float, float]
    base_rpy: tuple[float, float, float]
    lengths_m: tuple[float, float, float]
    radii_m: tuple[float, float, float]
    joint_names: tuple[str, str, str, str]
    limits: tuple[tuple[float, float], ...]

    @property
    def flexion_joints(self) -> tuple[str, str, str]:
        """The three joints that curl the finger (the first joint is abduction)."""
        return self.joint_names[1:]


def _finger(name, xyz, lengths, radii, rpy=(0.0, 0.0, 0.0)) -> FingerGeometry:
    if name == "thumb":
        joints = ("thumb_cmc_abd", "thumb_cmc_flex", "thumb_mcp", "thumb_ip")
        limits = ((-0.5, 1.2), (-0.4, 1.1), (-0.2, 1.0), (-0.3, 1.4))
    else:
        joints = (f"{name}_mcp_abd", f"{name}_mcp_flex", f"{name}_pip", f"{name}_dip")
        limits = ((-0.35, 0.35), (-0.3, 1.6), (0.0, 1.9), (0.0, 1.4))
    return FingerGeometry(name, xyz, rpy, lengths, radii, joints, limits)


@dataclass(frozen=True)
class HandGeometry:
    """Dimensions of the whole hand; the defaults are an adult's (see module docstring)."""

    palm_length_m: float = 0.09
    palm_width_m: float = 0.085
    palm_thickness_m: float = 0.028
    forearm_length_m: float = 0.26
    forearm_radius_m: float = 0.027
    wrist_limits: tuple[tuple[float, float], tuple[float, float]] = ((-1.2, 1.2), (-0.4, 0.6))
    fingers: tuple[FingerGeometry, ...] = field(
        default_factory=lambda: (
            # Thumb: rest frame turned distal-radial (yaw) and pronated (roll) so that its
            # flexion sweeps the tip across the front of the palm towards the fingers.
            _finger(
                "thumb", (0.022, 0.030, -0.010), (0.046, 0.034, 0.030), (0.0125, 0.0105, 0.0095), rpy=(-1.0, 0.0, 0.85)
            ),
            _finger("index", (0.086, 0.0305, 0.0), (0.046, 0.027, 0.021), (0.0098, 0.0088, 0.0080)),
            _finger("middle", (0.090, 0.0105, 0.0), (0.050, 0.032, 0.023), (0.0100, 0.0090, 0.0082)),
            _finger("ring", (0.086, -0.0095, 0.0), (0.046, 0.031, 0.022), (0.0095, 0.0086, 0.0078)),
            _finger("little", (0.078, -0.0290, 0.0), (0.038, 0.022, 0.020), (0.0085, 0.0077, 0.0070)),
        )
    )

    def finger(self, name: str) -> FingerGeometry:
        return next(f for f in self.fingers if f.name == name)

    def scaled(self, scale: float = 1.0, finger_length: dict[str, float] | None = None) -> HandGeometry:
        """Another hand: every dimension times ``scale``, then each finger's segment lengths
        times ``finger_length[name]`` (1.0 for fingers not named). Joint limits are kept.
        """
        factors = finger_length or {}
        unknown = sorted(set(factors) - set(FINGER_NAMES))
        if unknown:
            raise ValueError(f"unknown finger(s) {unknown}; fingers are {FINGER_NAMES}")
        fingers = tuple(
            replace(
                f,
                base_xyz_m=tuple(scale * v for v in f.base_xyz_m),
                lengths_m=tuple(scale * factors.get(f.name, 1.0) * v for v in f.lengths_m),
                radii_m=tuple(scale * v for v in f.radii_m),
            )
            for f in self.fingers
        )
        return replace(
            self,
            palm_length_m=scale * self.palm_length_m,
            palm_width_m=scale * self.palm_width_m,
            palm_thickness_m=scale * self.palm_thickness_m,
            forearm_length_m=scale * self.forearm_length_m,
            forearm_radius_m=scale * self.forearm_radius_m,
            fingers=fingers,
        )


ADULT_HAND = HandGeometry()


WRIST_JOINTS = ("wrist_flex", "wrist_deviation")


def joint_names(geometry: HandGeometry = ADULT_HAND) -> tuple[str, ...]:
    """The 22 revolute joints: wrist first, then each finger's four, proximal first."""
    return WRIST_JOINTS + tuple(j for f in geometry.fingers for j in f.joint_names)


def joint_limits(geometry: HandGeometry = ADULT_HAND) -> dict[str, tuple[float, float]]:
    """(lower, upper) of every joint (rad)."""
    limits = dict(zip(WRIST_JOINTS, geometry.wrist_limits))
    for f in geometry.fingers:
        limits.update(zip(f.joint_names, f.limits))
    return limits


def keypoint_links() -> tuple[str, ...]:
    """Link whose frame origin is each keypoint (KEYPOINT_NAMES order; wrist = the palm base).

    A finger's first keypoint is its base link (abduction and flexion share the centre);
    the next two are the middle and distal segment frames (PIP, DIP), then the tip.
    """
    links = ["palm"]
    for finger in FINGER_NAMES:
        links += [f"{finger}_base", f"{finger}_middle", f"{finger}_distal", f"{finger}_tip"]
    return tuple(links)


def _rot(axis, angle: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = axis_angle_matrix(axis, angle)
    return T


def link_poses(
    geometry: HandGeometry, q: dict[str, float], T_ref_hand: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """``T_ref_link`` of every link frame for joint angles ``q`` (missing joints 0, clipped to limits)."""
    limits = joint_limits(geometry)

    def angle(name: str) -> float:
        lo, hi = limits[name]
        return float(np.clip(q.get(name, 0.0), lo, hi))

    T0 = np.eye(4) if T_ref_hand is None else np.asarray(T_ref_hand, dtype=float)
    out = {"palm": T0}
    out["wrist_link"] = T0 @ _rot((0, 1, 0), angle("wrist_flex"))
    out["forearm"] = out["wrist_link"] @ _rot((0, 0, 1), angle("wrist_deviation"))
    for f in geometry.fingers:
        j_abd, j_flex, j_mid, j_dist = f.joint_names
        l0, l1, l2 = f.lengths_m
        base = T0 @ origin_matrix(f.base_xyz_m, f.base_rpy) @ _rot((0, 0, 1), angle(j_abd))
        proximal = base @ _rot((0, 1, 0), angle(j_flex))
        middle = proximal @ translation((l0, 0, 0)) @ _rot((0, 1, 0), angle(j_mid))
        distal = middle @ translation((l1, 0, 0)) @ _rot((0, 1, 0), angle(j_dist))
        out[f"{f.name}_base"] = base
        out[f"{f.name}_proximal"] = proximal
        out[f"{f.name}_middle"] = middle
        out[f"{f.name}_distal"] = distal
        out[f"{f.name}_tip"] = distal @ translation((l2, 0, 0))
    return out


def forward_kinematics(geometry: HandGeometry, q: dict[str, float], T_ref_hand: np.ndarray | None = None) -> np.ndarray:
    """The 21 keypoints (KEYPOINT_NAMES order) in the ``ref`` frame, shape (21, 3)."""
    poses = link_poses(geometry, q, T_ref_hand)
    return np.array([poses[name][:3, 3] for name in keypoint_links()])


def hand_length_m(geometry: HandGeometry = ADULT_HAND) -> float:
    """Wrist to the middle fingertip, fingers straight (the anthropometric hand length)."""
    return float(forward_kinematics(geometry, {})[KEYPOINT_NAMES.index("middle_tip"), 0])
