"""An articulated adult human right hand (with forearm) as a generated PyBullet URDF.

Hand frame (the base link, "palm"): origin at the wrist joint centre, x distal (from the
wrist towards the middle finger's knuckle), y radial (towards the thumb), z dorsal (out
of the back of the hand), so the palm faces -z. Lengths in metres, angles in radians.

Each long finger has four revolute joints (MCP abduction about z, MCP flexion, PIP, DIP,
all flexion about y, positive = curl towards the palm); the thumb has CMC abduction and
flexion, MCP and IP; two wrist joints carry the forearm. 22 joints in all. Segment
lengths follow the hand-length ratios of Buchholz, Armstrong & Goldstein (1992) for a
hand 0.19 m long; palm 0.09 m long and 0.085 m wide.

The 21 keypoints follow the MANO / OpenPose order: 0 wrist, then per finger (thumb,
index, middle, ring, little) four points from the base: MCP, PIP, DIP, tip (thumb: CMC,
MCP, IP, tip). Each is a link frame origin, so forward kinematics is PyBullet's.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "FingerGeometry",
    "HandGeometry",
    "ADULT_HAND",
    "FINGER_NAMES",
    "KEYPOINT_NAMES",
    "SKIN_RGBA",
    "hand_urdf",
    "Hand",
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
            _finger("thumb", (0.022, 0.030, -0.010), (0.046, 0.034, 0.030), (0.0125, 0.0105, 0.0095),
                    rpy=(-1.0, 0.0, 0.85)),
            _finger("index", (0.086, 0.0305, 0.0), (0.046, 0.027, 0.021), (0.0098, 0.0088, 0.0080)),
            _finger("middle", (0.090, 0.0105, 0.0), (0.050, 0.032, 0.023), (0.0100, 0.0090, 0.0082)),
            _finger("ring", (0.086, -0.0095, 0.0), (0.046, 0.031, 0.022), (0.0095, 0.0086, 0.0078)),
            _finger("little", (0.078, -0.0290, 0.0), (0.038, 0.022, 0.020), (0.0085, 0.0077, 0.0070)),
        )
    )

    def finger(self, name: str) -> FingerGeometry:
        return next(f for f in self.fingers if f.name == name)


ADULT_HAND = HandGeometry()


def _capsule_along_x(start_x: float, end_x: float, radius: float, rgba) -> str:
    """Visual + collision capsule whose cylinder spans x in [start_x, end_x] of the link."""
    length = max(end_x - start_x, 1e-4)
    centre = (start_x + end_x) / 2.0
    geometry = f'<capsule radius="{radius:.5f}" length="{length:.5f}"/>'
    origin = f'<origin xyz="{centre:.5f} 0 0" rpy="0 {math.pi / 2:.6f} 0"/>'
    colour = " ".join(f"{c:.3f}" for c in rgba)
    return (
        f'<visual>{origin}<geometry>{geometry}</geometry><material name="skin"><color rgba="{colour}"/>'
        f"</material></visual><collision>{origin}<geometry>{geometry}</geometry></collision>"
    )


def _link(name: str, body: str = "", mass: float = 0.01) -> str:
    inertia = '<inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>'
    return f'<link name="{name}"><inertial><mass value="{mass}"/>{inertia}</inertial>{body}</link>'


def _joint(name, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, limits=None) -> str:
    origin = f'<origin xyz="{xyz[0]:.5f} {xyz[1]:.5f} {xyz[2]:.5f}" rpy="{rpy[0]:.5f} {rpy[1]:.5f} {rpy[2]:.5f}"/>'
    if axis is None:
        return f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>{origin}</joint>'
    lower, upper = limits
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>{origin}'
        f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/><limit lower="{lower}" upper="{upper}" effort="10" velocity="5"/>'
        "</joint>"
    )


def hand_urdf(geometry: HandGeometry = ADULT_HAND, rgba=SKIN_RGBA) -> str:
    """The URDF text of the hand: palm base link, forearm, five three-segment fingers."""
    g = geometry
    colour = " ".join(f"{c:.3f}" for c in rgba)
    half_t = g.palm_thickness_m / 2.0
    palm_box = f'<box size="{g.palm_length_m - 0.01:.4f} {g.palm_width_m:.4f} {g.palm_thickness_m:.4f}"/>'
    palm_origin = f'<origin xyz="{(g.palm_length_m - 0.01) / 2 + 0.002:.4f} 0 0"/>'
    # Thenar eminence: the ball of the thumb, palmar and radial on the palm.
    thenar = f'<origin xyz="0.030 0.020 {-half_t + 0.004:.4f}" rpy="0 {math.pi / 2:.4f} 0.7"/>'
    thenar_geom = '<capsule radius="0.0125" length="0.030"/>'
    palm_body = (
        f'<visual>{palm_origin}<geometry>{palm_box}</geometry><material name="skin"><color rgba="{colour}"/>'
        f"</material></visual><collision>{palm_origin}<geometry>{palm_box}</geometry></collision>"
        f'<visual>{thenar}<geometry>{thenar_geom}</geometry><material name="skin"><color rgba="{colour}"/>'
        f"</material></visual><collision>{thenar}<geometry>{thenar_geom}</geometry></collision>"
    )
    parts = [_link("palm", palm_body, mass=0.3)]
    # Forearm behind the wrist (two wrist joints), tapering is not modelled.
    parts.append(_link("wrist_link"))
    parts.append(_link("forearm", _capsule_along_x(-g.forearm_length_m, -0.025, g.forearm_radius_m, rgba), 1.0))
    parts.append(_joint("wrist_flex", "palm", "wrist_link", axis=(0, 1, 0), limits=g.wrist_limits[0]))
    parts.append(_joint("wrist_deviation", "wrist_link", "forearm", axis=(0, 0, 1), limits=g.wrist_limits[1]))
    for f in g.fingers:
        j_abd, j_flex, j_mid, j_dist = f.joint_names
        seg = (f"{f.name}_proximal", f"{f.name}_middle", f"{f.name}_distal")
        r0, r1, r2 = f.radii_m
        l0, l1, l2 = f.lengths_m
        parts.append(_link(f"{f.name}_base"))
        parts.append(_link(seg[0], _capsule_along_x(0.0, l0, r0, rgba)))
        parts.append(_link(seg[1], _capsule_along_x(0.0, l1, r1, rgba)))
        # The distal capsule's cap ends at the fingertip point.
        parts.append(_link(seg[2], _capsule_along_x(0.0, l2 - r2, r2, rgba)))
        parts.append(_link(f"{f.name}_tip"))
        parts.append(_joint(j_abd, "palm", f"{f.name}_base", f.base_xyz_m, f.base_rpy, (0, 0, 1), f.limits[0]))
        parts.append(_joint(j_flex, f"{f.name}_base", seg[0], axis=(0, 1, 0), limits=f.limits[1]))
        parts.append(_joint(j_mid, seg[0], seg[1], (l0, 0, 0), axis=(0, 1, 0), limits=f.limits[2]))
        parts.append(_joint(j_dist, seg[1], seg[2], (l1, 0, 0), axis=(0, 1, 0), limits=f.limits[3]))
        parts.append(_joint(f"{f.name}_tip_joint", seg[2], f"{f.name}_tip", (l2, 0, 0)))
    text = '<robot name="human_hand">' + "".join(parts) + "</robot>"
    # One element per line: PyBullet's XML reader rejects very long lines.
    return '<?xml version="1.0"?>\n' + text.replace("><", ">\n<") + "\n"


def _keypoint_links() -> tuple[str, ...]:
    """Link whose frame origin is each keypoint (KEYPOINT_NAMES order; wrist = the palm base).

    A finger's first keypoint is its base link (abduction and flexion share the centre);
    the next two are the middle and distal segment frames (PIP, DIP), then the tip.
    """
    links = ["palm"]
    for finger in FINGER_NAMES:
        links += [f"{finger}_base", f"{finger}_middle", f"{finger}_distal", f"{finger}_tip"]
    return tuple(links)


class Hand:
    """A hand body loaded with a fixed base, posed kinematically (no motors, no gravity).

    Use :meth:`load`; then :meth:`set_pose` moves the whole hand+forearm and
    :meth:`reset_joints` sets joint angles instantly.
    """

    def __init__(self, client: int, body_id: int, geometry: HandGeometry):
        import pybullet as p

        self.client = client
        self.body_id = body_id
        self.geometry = geometry
        self._joint_index: dict[str, int] = {}
        self._link_index: dict[str, int] = {"palm": -1}
        self._limits: dict[str, tuple[float, float]] = {}
        for j in range(p.getNumJoints(body_id, physicsClientId=client)):
            info = p.getJointInfo(body_id, j, physicsClientId=client)
            name, kind, link = info[1].decode(), info[2], info[12].decode()
            self._link_index[link] = j
            if kind == p.JOINT_REVOLUTE:
                self._joint_index[name] = j
                self._limits[name] = (float(info[8]), float(info[9]))
        self._keypoint_link_ids = [self._link_index[name] for name in _keypoint_links()]

    @classmethod
    def load(cls, client: int, geometry: HandGeometry = ADULT_HAND, T_world_hand: np.ndarray | None = None) -> "Hand":
        """Generate the URDF, load it with a fixed base and return the hand."""
        import pybullet as p

        with tempfile.TemporaryDirectory(prefix="demograsp_hand_") as tmp:
            path = Path(tmp) / "hand.urdf"
            path.write_text(hand_urdf(geometry))
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        hand = cls(client, body, geometry)
        hand.set_pose(np.eye(4) if T_world_hand is None else T_world_hand)
        return hand

    @property
    def joint_names(self) -> list[str]:
        """Revolute joints in body order."""
        return list(self._joint_index)

    @property
    def joint_limits(self) -> dict[str, tuple[float, float]]:
        return dict(self._limits)

    def link_index(self, name: str) -> int:
        """PyBullet link index of a link name (palm = -1)."""
        return self._link_index[name]

    def finger_links(self, finger: str) -> list[int]:
        """Link indices of a finger's three segments, proximal first."""
        return [self._link_index[f"{finger}_{seg}"] for seg in ("proximal", "middle", "distal")]

    def set_pose(self, T_world_hand: np.ndarray) -> None:
        """Place the hand frame (wrist) at ``T_world_hand``."""
        import pybullet as p
        from scipy.spatial.transform import Rotation

        T = np.asarray(T_world_hand, dtype=float)
        quat = Rotation.from_matrix(T[:3, :3]).as_quat()
        p.resetBasePositionAndOrientation(self.body_id, T[:3, 3].tolist(), quat.tolist(), physicsClientId=self.client)

    def T_world_hand(self) -> np.ndarray:
        import pybullet as p

        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        return _pose_matrix(pos, quat)

    def reset_joints(self, q: dict[str, float]) -> None:
        """Set joint angles (radians), clipped to the joint limits; unnamed joints keep theirs."""
        import pybullet as p

        for name, value in q.items():
            lower, upper = self._limits[name]
            p.resetJointState(self.body_id, self._joint_index[name], float(np.clip(value, lower, upper)),
                              physicsClientId=self.client)

    def joint_positions(self) -> dict[str, float]:
        import pybullet as p

        return {
            name: float(p.getJointState(self.body_id, j, physicsClientId=self.client)[0])
            for name, j in self._joint_index.items()
        }

    def T_world_link(self, name: str) -> np.ndarray:
        """World pose of a link frame (forward kinematics)."""
        import pybullet as p

        index = self._link_index[name]
        if index < 0:
            return self.T_world_hand()
        state = p.getLinkState(self.body_id, index, computeForwardKinematics=True, physicsClientId=self.client)
        return _pose_matrix(state[4], state[5])

    def keypoints_world(self) -> np.ndarray:
        """The 21 keypoints (KEYPOINT_NAMES order) in the world frame, shape (21, 3)."""
        import pybullet as p

        points = np.empty((len(self._keypoint_link_ids), 3))
        for k, index in enumerate(self._keypoint_link_ids):
            if index < 0:
                points[k] = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)[0]
            else:
                points[k] = p.getLinkState(self.body_id, index, computeForwardKinematics=True,
                                           physicsClientId=self.client)[4]
        return points


def _pose_matrix(pos, quat) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = pos
    return T
