"""Oracle grasps: candidates computed from the object's TRUE pose and collision mesh.

No perception is involved, so these are for tests and benchmarks only (they measure the
simulated robot and physics, never the DemoGrasp pipeline). The candidates pinch the
object across its horizontal cross-section at a chosen height: from above across the
narrow axis, from the side across the narrow axis, then across the wide axis when the
gripper can open that far. Last come top-down grasps tilted away from the robot about
the closing axis: they pinch the same line but let the arm reach the back of the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demograsp.geometry import axis_angle_matrix
from sim.robot.grasping import GraspCandidate
from demograsp.hsr.gripper import fingertip_depth
from demograsp.hsr.ik import posture_distance
from demograsp.hsr.kinematics import MAX_OPENING_M
from sim.world.scene import TABLE_TOP_Z

__all__ = ["oracle_grasps", "OPENING_MARGIN_M"]

OPENING_MARGIN_M = 0.03  # approach this much wider than the object (1.5 cm each side)
PAD_CONTACT_FROM_TIP_M = 0.012  # pinch this far back from the fingertips
TIP_TABLE_CLEARANCE_M = 0.01  # includes the 2 mm the pads reach past the fingertip frames
PALM_OBJECT_CLEARANCE_M = 0.008
_BAND_M = 0.01  # half-height of the slice whose width is measured
_SURFACE_SAMPLES = 6000
_SLAB_M = 0.015  # half-width of the slab across the middle where the pinch width is measured


_HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0, 1.0])
TILTS_DEG = (20.0, 35.0)  # tilts from vertical of the top-down fallbacks
_MIN_TILT_LEVER = 0.3  # tilt only when the closing axis is this far from pointing at the robot


@dataclass(frozen=True)
class _Section:
    """A slice of the object's vertices: centre, widths along two horizontal axes."""

    centre: np.ndarray
    width_along: dict[str, float]


def _horizontal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Major and minor horizontal axes of a point set: the minor one is the direction of least width."""
    angles = np.radians(np.arange(0.0, 180.0, 1.0))
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    s = points[:, :2] @ directions.T
    widths = s.max(axis=0) - s.min(axis=0)
    k = int(np.argmin(widths))
    minor = np.append(directions[k], 0.0)
    major = np.array([-minor[1], minor[0], 0.0])
    return major, minor


def _section(
    points: np.ndarray, z: float, axes: dict[str, np.ndarray], closing: str, com: np.ndarray
) -> _Section | None:
    """The slice at height ``z`` through the centre of mass along the non-closing axis.

    The width across ``closing`` is measured only in a slab through the centre of mass, so
    a curved object (a banana) is pinched where it is and with its weight on the pinch line.
    """
    band = points[np.abs(points[:, 2] - z) <= _BAND_M]
    if len(band) < 4:
        return None
    other = "major" if closing == "minor" else "minor"
    s_other = band @ axes[other]
    at = float(np.clip(com @ axes[other], s_other.min(), s_other.max()))
    slab = band[np.abs(s_other - at) <= _SLAB_M]
    if len(slab) < 4:
        return None
    s_close = slab @ axes[closing]
    centre = axes[closing] * (s_close.max() + s_close.min()) / 2 + axes[other] * at
    centre[2] = z
    widths = {closing: float(s_close.max() - s_close.min()), other: float(s_other.max() - s_other.min())}
    return _Section(centre, widths)


def _frame(approach: np.ndarray, closing: np.ndarray, position: np.ndarray) -> np.ndarray:
    """hand_palm_link pose: z = approach, y = finger closing direction."""
    z = approach / np.linalg.norm(approach)
    y = closing - z * (closing @ z)
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, position
    return T


def _opening(width: float) -> float | None:
    opening = width + OPENING_MARGIN_M
    if opening > MAX_OPENING_M:
        opening = MAX_OPENING_M if width + 0.01 <= MAX_OPENING_M else None
    return opening


def _top_down(points, z_lo, z_hi, closing_name, axes, com) -> GraspCandidate | None:
    """From above, fingers closing along ``axes[closing_name]``."""
    width_guess = _section(points, z_hi - 0.03, axes, closing_name, com)
    if width_guess is None:
        return None
    depth = fingertip_depth(width_guess.width_along[closing_name]) - PAD_CONTACT_FROM_TIP_M
    # Pinch as deep as the palm allows, but keep the fingertips off the table ...
    z_floor = max(z_lo, TABLE_TOP_Z)
    z_low = max(z_hi + PALM_OBJECT_CLEARANCE_M - depth, z_floor + PAD_CONTACT_FROM_TIP_M + TIP_TABLE_CLEARANCE_M)
    # ... and, within the lowest 2 cm of that, where the object is widest (the equator of a
    # rounded object): pads squeezing above it would push the object down and slip off.
    best = None
    for z in np.arange(z_low, max(z_low, min(z_low + 0.02, z_hi - 0.01)) + 1e-9, 0.004):
        section = _section(points, float(z), axes, closing_name, com)
        if section is not None and (best is None or section.width_along[closing_name] > best.width_along[closing_name] + 1e-3):
            best = section
    section = best
    if section is None:
        return None
    opening = _opening(section.width_along[closing_name])
    if opening is None:
        return None
    depth = fingertip_depth(section.width_along[closing_name]) - PAD_CONTACT_FROM_TIP_M
    position = section.centre + np.array([0.0, 0.0, depth])
    T = _frame(np.array([0.0, 0.0, -1.0]), axes[closing_name], position)
    return GraspCandidate(T, opening, f"top_{closing_name}")


def _side(points, z_lo, z_hi, closing_name, axes, com, robot_xy) -> GraspCandidate | None:
    """Horizontally from the robot's side, fingers closing along ``axes[closing_name]`` at mid height."""
    z = float(np.clip((z_lo + z_hi) / 2, z_lo + 0.035, z_hi - 0.015))
    section = _section(points, z, axes, closing_name, com)
    if section is None:
        return None
    opening = _opening(section.width_along[closing_name])
    if opening is None:
        return None
    other = "minor" if closing_name == "major" else "major"
    approach = axes[other].copy()
    if approach[:2] @ (section.centre[:2] - robot_xy) < 0:
        approach = -approach  # come from the robot's side of the object
    depth = fingertip_depth(section.width_along[closing_name]) - PAD_CONTACT_FROM_TIP_M
    half_extent = section.width_along[other] / 2
    # Pinch through the centre unless the palm would hit the object first.
    back = max(0.0, half_extent + PALM_OBJECT_CLEARANCE_M - depth)
    grip = section.centre - approach * back
    T = _frame(approach, axes[closing_name], grip - approach * depth)
    return GraspCandidate(T, opening, f"side_{closing_name}")


def _tilted(candidate: GraspCandidate, robot_xy: np.ndarray, tilt_deg: float) -> GraspCandidate | None:
    """A top-down candidate turned about its closing axis through its pinch line, leaning away from the robot.

    The pinch (its fingertip contact line) stays where it is, so the fingers close on the
    same slice; the palm comes from further above the robot's side, which the arm reaches
    better when the object lies at the back of the table.
    """
    T = candidate.T_world_palm
    depth = fingertip_depth(candidate.opening_m - OPENING_MARGIN_M) - PAD_CONTACT_FROM_TIP_M
    pinch = T[:3, 3] + T[:3, 2] * depth
    away = pinch[:2] - robot_xy
    away = np.append(away / np.linalg.norm(away), 0.0)
    axis = T[:3, 1]
    lean = np.cross(axis, np.array([0.0, 0.0, 1.0]))  # horizontal, across the closing axis
    if np.linalg.norm(lean) < _MIN_TILT_LEVER or abs(lean @ away) < _MIN_TILT_LEVER:
        return None
    out = np.eye(4)
    for a in (np.radians(tilt_deg), -np.radians(tilt_deg)):  # the sense whose approach leans away
        out[:3, :3] = axis_angle_matrix(axis, a) @ T[:3, :3]
        if out[:2, 2] @ away[:2] > 0:
            break
    out[:3, 3] = pinch - out[:3, 2] * depth
    return GraspCandidate(out, candidate.opening_m, f"{candidate.label}_tilted{tilt_deg:.0f}")


def oracle_grasps(scene, target_name: str, robot_xy=(0.0, 0.0)) -> list[GraspCandidate]:
    """Grasp candidates for one object of a scene, from its true pose and collision mesh.

    Args:
        scene: the :class:`sim.world.scene.Scene`.
        target_name: which object.
        robot_xy: where the robot's base is (side grasps come from this side).

    Returns:
        Candidates in order of preference: top-down narrow, side narrow, top-down wide, side wide
        (those the gripper can open for), each the nearer of its two symmetric twins first;
        then the top-down ones tilted away from the robot (see :data:`TILTS_DEG`).
    """
    from sim.world.objects import object_mesh

    placed = scene.object_named(target_name)
    mesh = object_mesh(placed.spec, collision=True)
    T = scene.pose(target_name)
    # Surface samples, not vertices: flat sides of a mesh have vertices only at their edges.
    import trimesh

    samples, _ = trimesh.sample.sample_surface(mesh, _SURFACE_SAMPLES, seed=0)
    samples = np.vstack([samples, mesh.vertices])
    points = samples @ T[:3, :3].T + T[:3, 3]
    import pybullet as p

    com = np.asarray(p.getBasePositionAndOrientation(placed.body_id, physicsClientId=scene.client)[0])
    major, minor = _horizontal_axes(points)
    axes = {"minor": minor, "major": major}
    z_lo, z_hi = float(points[:, 2].min()), float(points[:, 2].max())
    robot_xy = np.asarray(robot_xy, dtype=float)
    makers = (
        lambda: _top_down(points, z_lo, z_hi, "minor", axes, com),
        lambda: _side(points, z_lo, z_hi, "minor", axes, com, robot_xy),
        lambda: _top_down(points, z_lo, z_hi, "major", axes, com),
        lambda: _side(points, z_lo, z_hi, "major", axes, com, robot_xy),
    )
    firsts, twins = [], []
    for candidate in (make() for make in makers):
        if candidate is None:
            continue
        # The gripper is symmetric: the same grasp turned half a turn about the approach axis.
        twin = GraspCandidate(candidate.T_world_palm @ _HALF_TURN_Z, candidate.opening_m, candidate.label + "_turned")
        pair = sorted((candidate, twin), key=lambda c: posture_distance(c.T_world_palm, robot_xy))
        firsts.append(pair[0])
        twins.append(pair[1])
    tilted = []
    for tilt in TILTS_DEG:
        for candidate in firsts + twins:
            if candidate.label.startswith("top_"):
                turned = _tilted(candidate, robot_xy, tilt)
                if turned is not None:
                    tilted.append(turned)
    return firsts + twins + tilted
