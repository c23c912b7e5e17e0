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

from demograsp.geometry import axis_angle_matrix, frame_from_axes
from demograsp.hsr.gripper import PAD_CONTACT_FROM_TIP_M, approach_opening, palm_to_pad_depth
from demograsp.hsr.ik import posture_distance
from sim.config import OracleConfig
from sim.robot.grasping import GraspCandidate

__all__ = ["oracle_grasps"]

_HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0, 1.0])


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
    points: np.ndarray, z: float, axes: dict[str, np.ndarray], closing: str, com: np.ndarray, cfg: OracleConfig
) -> _Section | None:
    """The slice at height ``z`` through the centre of mass along the non-closing axis.

    The width across ``closing`` is measured only in a slab through the centre of mass, so
    a curved object (a banana) is pinched where it is and with its weight on the pinch line.
    """
    band = points[np.abs(points[:, 2] - z) <= cfg.band_m]
    if len(band) < 4:
        return None
    other = "major" if closing == "minor" else "minor"
    s_other = band @ axes[other]
    at = float(np.clip(com @ axes[other], s_other.min(), s_other.max()))
    slab = band[np.abs(s_other - at) <= cfg.slab_m]
    if len(slab) < 4:
        return None
    s_close = slab @ axes[closing]
    centre = axes[closing] * (s_close.max() + s_close.min()) / 2 + axes[other] * at
    centre[2] = z
    widths = {closing: float(s_close.max() - s_close.min()), other: float(s_other.max() - s_other.min())}
    return _Section(centre, widths)


def _top_down(points, z_lo, z_hi, closing_name, axes, com, top_z, cfg: OracleConfig) -> GraspCandidate | None:
    """From above, fingers closing along ``axes[closing_name]``."""
    # the width a little below the top (within the object for flat ones too)
    width_guess = _section(points, max(z_hi - 0.03, (z_lo + z_hi) / 2), axes, closing_name, com, cfg)
    if width_guess is None:
        return None
    depth = palm_to_pad_depth(width_guess.width_along[closing_name])
    # Pinch as deep as the palm allows, but keep the fingertips off the table ...
    z_floor = max(z_lo, top_z)
    z_low = max(
        z_hi + cfg.palm_object_clearance_m - depth, z_floor + PAD_CONTACT_FROM_TIP_M + cfg.tip_table_clearance_m
    )
    # ... and, within the lowest 2 cm of that, where the object is widest (the equator of a
    # rounded object): pads squeezing above it would push the object down and slip off.
    best = None
    for z in np.arange(z_low, max(z_low, min(z_low + 0.02, z_hi - 0.01)) + 1e-9, 0.004):
        section = _section(points, float(z), axes, closing_name, com, cfg)
        if section is not None and (
            best is None or section.width_along[closing_name] > best.width_along[closing_name] + 1e-3
        ):
            best = section
    section = best
    if section is None:
        return None
    width = section.width_along[closing_name]
    opening = approach_opening(width)
    if opening is None:
        return None
    position = section.centre + np.array([0.0, 0.0, palm_to_pad_depth(width)])
    T = frame_from_axes(np.array([0.0, 0.0, -1.0]), axes[closing_name], position)
    return GraspCandidate(T, opening, f"top_{closing_name}", width_m=width)


def _side(points, z_lo, z_hi, closing_name, axes, com, robot_xy, cfg: OracleConfig) -> GraspCandidate | None:
    """Horizontally from the robot's side, fingers closing along ``axes[closing_name]`` at mid height."""
    z = float(np.clip((z_lo + z_hi) / 2, z_lo + 0.035, z_hi - 0.015))
    section = _section(points, z, axes, closing_name, com, cfg)
    if section is None:
        return None
    width = section.width_along[closing_name]
    opening = approach_opening(width)
    if opening is None:
        return None
    other = "minor" if closing_name == "major" else "major"
    approach = axes[other].copy()
    if approach[:2] @ (section.centre[:2] - robot_xy) < 0:
        approach = -approach  # come from the robot's side of the object
    depth = palm_to_pad_depth(width)
    half_extent = section.width_along[other] / 2
    # Pinch through the centre unless the palm would hit the object first.
    back = max(0.0, half_extent + cfg.palm_object_clearance_m - depth)
    grip = section.centre - approach * back
    T = frame_from_axes(approach, axes[closing_name], grip - approach * depth)
    return GraspCandidate(T, opening, f"side_{closing_name}", width_m=width)


def _tilted(
    candidate: GraspCandidate, robot_xy: np.ndarray, tilt_deg: float, cfg: OracleConfig
) -> GraspCandidate | None:
    """A top-down candidate turned about its closing axis through its pinch line, leaning away from the robot.

    The pinch (its fingertip contact line) stays where it is, so the fingers close on the
    same slice; the palm comes from further above the robot's side, which the arm reaches
    better when the object lies at the back of the table.
    """
    T = candidate.T_world_palm
    # The pinch depth from the object's width there: recovering it from the opening would be
    # wrong where the opening was capped at the gripper's range.
    depth = palm_to_pad_depth(candidate.width_m)
    pinch = T[:3, 3] + T[:3, 2] * depth
    away = pinch[:2] - robot_xy
    away = np.append(away / np.linalg.norm(away), 0.0)
    axis = T[:3, 1]
    lean = np.cross(axis, np.array([0.0, 0.0, 1.0]))  # horizontal, across the closing axis
    if np.linalg.norm(lean) < cfg.min_tilt_lever or abs(lean @ away) < cfg.min_tilt_lever:
        return None
    out = np.eye(4)
    for a in (np.radians(tilt_deg), -np.radians(tilt_deg)):  # the sense whose approach leans away
        out[:3, :3] = axis_angle_matrix(axis, a) @ T[:3, :3]
        if out[:2, 2] @ away[:2] > 0:
            break
    out[:3, 3] = pinch - out[:3, 2] * depth
    return GraspCandidate(
        out, candidate.opening_m, f"{candidate.label}_tilted{tilt_deg:.0f}", width_m=candidate.width_m
    )


def oracle_grasps(
    scene, target_name: str, robot_xy=(0.0, 0.0), config: OracleConfig = OracleConfig()
) -> list[GraspCandidate]:
    """Grasp candidates for one object of a scene, from its true pose and collision mesh.

    Args:
        scene: the :class:`sim.world.scene.Scene`.
        target_name: which object.
        robot_xy: where the robot's base is (side grasps come from this side).
        config: the oracle's settings.

    Returns:
        Candidates in order of preference: top-down narrow, side narrow, top-down wide, side wide
        (those the gripper can open for), each the nearer of its two symmetric twins first;
        then the top-down ones tilted away from the robot (``config.tilts_deg``).
    """
    from sim.world.objects import object_mesh

    placed = scene.object_named(target_name)
    mesh = object_mesh(placed.spec, collision=True)
    T = scene.pose(target_name)
    # Surface samples, not vertices: flat sides of a mesh have vertices only at their edges.
    import trimesh

    samples, _ = trimesh.sample.sample_surface(mesh, config.surface_samples, seed=0)
    samples = np.vstack([samples, mesh.vertices])
    points = samples @ T[:3, :3].T + T[:3, 3]
    import pybullet as p

    com = np.asarray(p.getBasePositionAndOrientation(placed.body_id, physicsClientId=scene.client)[0])
    major, minor = _horizontal_axes(points)
    axes = {"minor": minor, "major": major}
    z_lo, z_hi = float(points[:, 2].min()), float(points[:, 2].max())
    robot_xy = np.asarray(robot_xy, dtype=float)
    top_z = scene.table.top_z_m
    makers = (
        lambda: _top_down(points, z_lo, z_hi, "minor", axes, com, top_z, config),
        lambda: _side(points, z_lo, z_hi, "minor", axes, com, robot_xy, config),
        lambda: _top_down(points, z_lo, z_hi, "major", axes, com, top_z, config),
        lambda: _side(points, z_lo, z_hi, "major", axes, com, robot_xy, config),
    )
    firsts, twins = [], []
    for candidate in (make() for make in makers):
        if candidate is None:
            continue
        # The gripper is symmetric: the same grasp turned half a turn about the approach axis.
        twin = GraspCandidate(
            candidate.T_world_palm @ _HALF_TURN_Z,
            candidate.opening_m,
            candidate.label + "_turned",
            width_m=candidate.width_m,
        )
        pair = sorted((candidate, twin), key=lambda c: posture_distance(c.T_world_palm, robot_xy))
        firsts.append(pair[0])
        twins.append(pair[1])
    tilted = []
    for tilt in config.tilts_deg:
        for candidate in firsts + twins:
            if candidate.label.startswith("top_"):
                turned = _tilted(candidate, robot_xy, tilt, config)
                if turned is not None:
                    tilted.append(turned)
    return firsts + twins + tilted
