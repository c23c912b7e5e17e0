"""The hand model as URDF text (loaded by the demonstrator into PyBullet)."""

from __future__ import annotations

import math

from demograsp.hand.model import ADULT_HAND, SKIN_RGBA, HandGeometry

__all__ = ["hand_urdf"]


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
