"""A human grasp of an object: place the open hand by the grasp kind, close the fingers.

Grasp kinds come from the registry :data:`GRASP_KINDS` (``side``, ``top``). A kind
proposes hand placements relative to the object, computed from its mesh: the palm
faces the object (from the side, or from above), the thumb and fingers close across the
object's narrow horizontal width. For each placement the open hand is moved in along
the palm normal until it is ``approach_gap_m`` from the object, then every finger closes
joint by joint like GraspIt's auto-grasp: all flexion joints turn together, a joint stops
when the segment it drives (or a more distal one) touches the object, found by
bisection to within ``contact_tol_m`` using ``p.getClosestPoints``. The best placement
(most fingers in contact, thumb and index opposing across the narrow width) wins.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from demograsp.errors import InputError, UnreachableError
from demograsp.grasp_kinds import GRASP_KIND_HELP
from demograsp.hand import ADULT_HAND, FINGER_NAMES, KEYPOINT_NAMES
from sim.demonstrator.hand_body import HandBody

__all__ = ["GraspConfig", "HandGrasp", "GraspKind", "GRASP_KINDS", "grasp_kind", "pose_grasp", "finger_distances"]


@dataclass(frozen=True)
class GraspConfig:
    """Tolerances and step sizes of the grasp search (metres, radians)."""

    contact_tol_m: float = 0.001
    max_penetration_m: float = 0.002
    approach_gap_m: float = 0.003
    step_rad: float = 0.04
    bisection_steps: int = 8
    min_fingers: int = 3  # thumb plus at least two fingers
    min_grip: float = 0.3  # thumb and fingers must push from opposing sides (see HandGrasp.grip)


# Open posture, and how each finger closes: a sequence of phases, each a rate per joint
# (radians per step unit). Long fingers turn MCP, PIP and DIP together (PIP fastest, as
# people do); the thumb first swings out of the palm plane (palmar abduction), then curls.
_OPEN = {"mcp_abd": 0.0, "mcp_flex": 0.05, "pip": 0.05, "dip": 0.03}
_SPREAD = {"index": 0.06, "middle": 0.0, "ring": -0.06, "little": -0.14}
_THUMB_OPEN = {"thumb_cmc_abd": -0.3, "thumb_cmc_flex": -0.4, "thumb_mcp": 0.0, "thumb_ip": 0.0}
_FINGER_PHASES = ({"mcp_flex": 1.0, "pip": 1.15, "dip": 0.8},)
_THUMB_PHASES = (
    {"thumb_cmc_abd": 1.0, "thumb_cmc_flex": 0.35},
    {"thumb_cmc_flex": 0.5, "thumb_mcp": 0.8, "thumb_ip": 1.0},
)
# The first segment of the thumb is moved by both CMC joints.
_DRIVEN_SEGMENT = {
    "thumb_cmc_abd": 0,
    "thumb_cmc_flex": 0,
    "thumb_mcp": 1,
    "thumb_ip": 2,
    "mcp_flex": 0,
    "pip": 1,
    "dip": 2,
}


@dataclass
class HandGrasp:
    """A posed grasp: where the hand is on the object and its joint angles.

    Attributes:
        kind: the grasp kind's name.
        T_object_hand: the hand (wrist) frame in the object frame.
        joint_positions: every hand joint, radians.
        fingers_in_contact: fingers with a segment within the contact tolerance.
        min_distance_m: smallest hand-object signed distance (negative = penetration).
        opposition: |cos| of the thumb-tip-to-index-tip direction with the object's narrow axis.
        grip: how much the thumb's contact opposes the other fingers': minus the cosine between
            the object's surface normal at the thumb's most distal touching segment and the mean
            normal at the other fingers' (1 = squeezing from opposite sides, -1 = a flat press).
    """

    kind: str
    T_object_hand: np.ndarray
    joint_positions: dict[str, float]
    fingers_in_contact: list[str]
    min_distance_m: float
    opposition: float
    grip: float = 0.0

    def score(self) -> float:
        thumb = 1.0 if "thumb" in self.fingers_in_contact else -10.0
        return len(self.fingers_in_contact) + thumb + 2.0 * self.opposition + self.grip


@dataclass(frozen=True)
class _ObjectFrame:
    """The object's mesh summarised in its own frame: centre, axes, extents."""

    centre: np.ndarray  # bounding-box centre
    narrow: np.ndarray  # horizontal axis of the smallest width (unit)
    long: np.ndarray  # horizontal axis perpendicular to it
    half_extent: np.ndarray  # half sizes along (narrow, long, z)


def _object_frame(vertices: np.ndarray) -> _ObjectFrame:
    xy = vertices[:, :2] - vertices[:, :2].mean(axis=0)
    # Narrow axis = the horizontal direction with the smallest width (sampled finely:
    # PCA misses it on square-ish boxes).
    angles = np.linspace(0.0, np.pi, 90, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    widths = np.ptp(xy @ directions.T, axis=0)
    a = directions[int(np.argmin(widths))]
    narrow = np.array([a[0], a[1], 0.0])
    long = np.array([-a[1], a[0], 0.0])
    axes = np.stack([narrow, long, [0.0, 0.0, 1.0]])
    coords = vertices @ axes.T
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    centre = ((lo + hi) / 2.0) @ axes
    return _ObjectFrame(centre, narrow, long, (hi - lo) / 2.0)


@dataclass(frozen=True)
class GraspKind:
    """A named way to hold an object.

    Attributes:
        name: registry key.
        description: one line for ``--help``.
        placements: object summary -> candidate (R_object_hand, palm centre in object frame,
            palm point in hand frame) tuples.
        wrist: wrist joint angles that turn the forearm the way a person's arm would come in.
    """

    name: str
    description: str
    placements: Callable[[_ObjectFrame], list[tuple[np.ndarray, np.ndarray, np.ndarray]]]
    wrist: dict[str, float] = field(default_factory=dict)


def _rotation(x_axis, y_axis) -> np.ndarray:
    x = np.asarray(x_axis, dtype=float)
    y = np.asarray(y_axis, dtype=float)
    return np.stack([x, y, np.cross(x, y)], axis=1)


# Where the object's centre line sits in front of the palm (hand frame): distances from
# the wrist along the fingers (the thumb wraps the proximal side), and across the palm.
_PALM_X = (0.045, 0.06, 0.075, 0.09)
_PALM_Y = (0.0, 0.015)
_SIDE_ROLL = (0.0, 0.35)  # hand turned about the palm normal, fingers pointing a little down


def _roll(R: np.ndarray, angle: float) -> np.ndarray:
    """R turned by ``angle`` about its own z axis (the palm normal)."""
    c, s = np.cos(angle), np.sin(angle)
    return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _side_placements(obj: _ObjectFrame):
    """Palm against the object's end (along its long axis), thumb up, fingers round the narrow width."""
    up = np.array([0.0, 0.0, 1.0])
    out = []
    for sign in (1.0, -1.0):
        approach = sign * obj.long  # palm normal, hand -> object
        R = _rotation(np.cross(up, -approach), up)  # x = y cross z with z = -approach
        for roll in _SIDE_ROLL:
            for x in _PALM_X:
                for y in _PALM_Y:
                    out.append((_roll(R, roll), obj.centre + 0.1 * obj.half_extent[2] * up, np.array([x, y, 0.0])))
    return out


def _top_placements(obj: _ObjectFrame):
    """Palm down on the object's top, fingers and thumb round the narrow width."""
    down = np.array([0.0, 0.0, -1.0])
    out = []
    for sign in (1.0, -1.0):
        x_axis = sign * obj.narrow
        R = _rotation(x_axis, np.cross(-down, x_axis))  # z (dorsal) up
        top = obj.centre + obj.half_extent[2] * np.array([0.0, 0.0, 1.0])
        for x in _PALM_X:
            for y in _PALM_Y:
                out.append((R, top, np.array([x, y, 0.0])))
    return out


# One entry per name of demograsp.grasp_kinds.GRASP_KINDS (a test checks they agree).
GRASP_KINDS: dict[str, GraspKind] = {
    "side": GraspKind("side", GRASP_KIND_HELP["side"], _side_placements, {"wrist_deviation": 0.45}),
    "top": GraspKind("top", GRASP_KIND_HELP["top"], _top_placements, {"wrist_flex": 0.45}),
}


def grasp_kind(name: str) -> GraspKind:
    """Look a grasp kind up by name; InputError listing the known kinds."""
    try:
        return GRASP_KINDS[name]
    except KeyError:
        raise InputError(f"--grasp {name!r}: unknown grasp kind; choose one of {', '.join(GRASP_KINDS)}") from None


def finger_distances(hand: HandBody, object_id: int, links: list[int], horizon_m: float = 0.05) -> np.ndarray:
    """Signed closest distance of each hand link to the object (horizon_m when farther)."""
    import pybullet as p

    out = np.full(len(links), horizon_m)
    for k, link in enumerate(links):
        points = p.getClosestPoints(hand.body_id, object_id, horizon_m, linkIndexA=link, physicsClientId=hand.client)
        if points:
            out[k] = min(pt[8] for pt in points)
    return out


def _contact_normal(hand: HandBody, object_id: int, finger: str, tol_m: float) -> np.ndarray:
    """Object surface normal (towards the hand) at the finger's most distal touching segment."""
    import pybullet as p

    for link in reversed(hand.finger_links(finger)):
        points = p.getClosestPoints(hand.body_id, object_id, tol_m, linkIndexA=link, physicsClientId=hand.client)
        if points:
            closest = min(points, key=lambda pt: pt[8])
            return np.asarray(closest[7], dtype=float)
    return np.zeros(3)


def _hand_distance(hand: HandBody, object_id: int) -> float:
    import pybullet as p

    points = p.getClosestPoints(hand.body_id, object_id, 0.2, physicsClientId=hand.client)
    return min((pt[8] for pt in points), default=0.2)


def _open_posture(hand: HandBody, wrist: dict[str, float]) -> dict[str, float]:
    q = {name: 0.0 for name in hand.joint_names}
    for finger in FINGER_NAMES[1:]:
        for joint, value in _OPEN.items():
            q[f"{finger}_{joint}"] = value
        q[f"{finger}_mcp_abd"] = _SPREAD[finger]
    q.update(_THUMB_OPEN)
    q.update(wrist)
    return q


def _phases(finger: str) -> list[dict[str, float]]:
    """The closing phases of a finger with full joint names."""
    if finger == "thumb":
        return [dict(phase) for phase in _THUMB_PHASES]
    return [{f"{finger}_{joint}": rate for joint, rate in phase.items()} for phase in _FINGER_PHASES]


def _segment(joint: str) -> int:
    return _DRIVEN_SEGMENT[joint] if joint.startswith("thumb") else _DRIVEN_SEGMENT[joint.split("_", 1)[1]]


def _close_finger(hand: HandBody, object_id: int, finger: str, config: GraspConfig) -> None:
    """Close one finger phase by phase until its segments touch the object or joints hit limits."""
    links = hand.finger_links(finger)
    limits = hand.joint_limits
    stopped: set[str] = set()
    for phase in _phases(finger):
        joints = list(phase)
        rates = np.array([phase[j] for j in joints])
        upper = np.array([limits[j][1] for j in joints])
        segment = np.array([_segment(j) for j in joints])
        current = hand.joint_positions()
        q = np.array([current[j] for j in joints])
        active = np.array([j not in stopped for j in joints])

        def apply(values, joints=joints):
            hand.reset_joints(dict(zip(joints, values)))
            return finger_distances(hand, object_id, links)

        for _ in range(400):
            active &= q < upper - 1e-6
            if not active.any():
                break
            q_try = np.minimum(q + config.step_rad * rates * active, upper)
            d = apply(q_try)
            if d.min() < 0.0:  # crossed into the object: bisect back to the first touch
                lo, hi = 0.0, 1.0
                for _ in range(config.bisection_steps):
                    mid = (lo + hi) / 2.0
                    if apply(q + (q_try - q) * mid).min() < 0.0:
                        hi = mid
                    else:
                        lo = mid
                q_try = q + (q_try - q) * lo
                d = apply(q_try)
                touching = d <= max(config.contact_tol_m, float(d.min()) + 1e-9)
            else:
                touching = d <= config.contact_tol_m
            q = q_try
            if touching.any():
                # a touching segment stops its own joint and every more proximal one
                active &= segment > int(np.flatnonzero(touching).max())
        hand.reset_joints(dict(zip(joints, q)))
        # joints stopped by a touch stay put in later phases (those at a limit cannot move on anyway)
        stopped |= {j for j, on in zip(joints, active) if not on}


def _try_placement(hand, object_id, kind, R, centre_object, palm_point, axes, config) -> HandGrasp | None:
    """Approach along the palm normal to the gap, close all fingers, measure the result."""
    half_t = hand.geometry.palm_thickness_m / 2.0
    palm_point = palm_point + np.array([0.0, 0.0, -half_t])
    approach = R @ np.array([0.0, 0.0, -1.0])
    hand.reset_joints(_open_posture(hand, kind.wrist))

    def place(standoff_m: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = centre_object - approach * standoff_m - R @ palm_point
        hand.set_pose(T)
        return T

    # Bisection on how far back the palm stands: largest distance that still touches the gap.
    far, near = float(np.linalg.norm(axes.half_extent)) + 0.15, 0.0
    place(far)
    if _hand_distance(hand, object_id) < config.approach_gap_m:
        return None
    for _ in range(20):
        mid = (far + near) / 2.0
        place(mid)
        if _hand_distance(hand, object_id) >= config.approach_gap_m:
            far = mid
        else:
            near = mid
    T_object_hand = place(far)
    for finger in FINGER_NAMES:
        _close_finger(hand, object_id, finger, config)
    import pybullet as p

    all_links = [-1] + list(range(p.getNumJoints(hand.body_id, physicsClientId=hand.client)))
    min_d = float(finger_distances(hand, object_id, all_links).min())
    touching = [
        f
        for f in FINGER_NAMES
        if finger_distances(hand, object_id, hand.finger_links(f)).min() <= config.contact_tol_m + 1e-4
    ]
    normals = {f: _contact_normal(hand, object_id, f, config.contact_tol_m + 1e-4) for f in touching}
    others = [normals[f] for f in touching if f != "thumb"]
    grip = -1.0
    if "thumb" in normals and others:
        mean = np.mean(others, axis=0)
        grip = -float(normals["thumb"] @ mean) / max(float(np.linalg.norm(mean)), 1e-9)
    kp = hand.keypoints_world()
    names = list(KEYPOINT_NAMES)
    pinch = kp[names.index("index_tip")] - kp[names.index("thumb_tip")]
    # the object frame is the world frame here
    opposition = abs(float(pinch @ axes.narrow)) / max(float(np.linalg.norm(pinch)), 1e-9)
    return HandGrasp(kind.name, T_object_hand.copy(), hand.joint_positions(), touching, min_d, opposition, grip)


def pose_grasp(
    hand: HandBody, object_id: int, vertices_object: np.ndarray, kind_name: str, config: GraspConfig = GraspConfig()
) -> HandGrasp:
    """Find a grasp of the named kind on an object placed at the world origin.

    Args:
        hand: a loaded hand; left posed in the chosen grasp.
        object_id: the object's body, whose base-link frame must be the world frame.
        vertices_object: the object's mesh vertices in its frame (metres).
        kind_name: a key of :data:`GRASP_KINDS`.

    Raises:
        InputError: unknown grasp kind.
        UnreachableError: no placement gives the thumb and two fingers in contact without
            penetrating more than ``config.max_penetration_m`` (object too big or too small).
    """
    kind = grasp_kind(kind_name)
    axes = _object_frame(np.asarray(vertices_object, dtype=float))
    # The placements are laid out for the adult palm; smaller and larger hands scale them.
    palm_scale = hand.geometry.palm_length_m / ADULT_HAND.palm_length_m
    best: HandGrasp | None = None
    for R, centre, palm_point in kind.placements(axes):
        grasp = _try_placement(hand, object_id, kind, R, centre, palm_scale * palm_point, axes, config)
        if grasp is None or grasp.min_distance_m < -config.max_penetration_m:
            continue
        if len(grasp.fingers_in_contact) < config.min_fingers or "thumb" not in grasp.fingers_in_contact:
            continue
        if grasp.grip < config.min_grip:
            continue
        if best is None or grasp.score() > best.score():
            best = grasp
    if best is None:
        size = np.round(2 * axes.half_extent, 3).tolist()
        raise UnreachableError(
            f"no {kind_name!r} hand grasp found for this object (size {size} m along its narrow, long, up axes): "
            "the thumb and two fingers could not close on it from opposite sides; "
            "try the other --grasp kind or a hand-sized object"
        )
    hand.set_pose(best.T_object_hand)
    hand.reset_joints(best.joint_positions)
    return best
