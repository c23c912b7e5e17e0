"""The hand model as URDF text (loaded by the demonstrator into PyBullet), written from its solids."""

from __future__ import annotations

from demograsp.hand.model import ADULT_HAND, SKIN_RGBA, HandGeometry
from demograsp.hand.shapes import HandShape, hand_shapes

__all__ = ["hand_urdf"]


def _solid(shape: HandShape, rgba) -> str:
    """Visual + collision elements of one solid."""
    (x, y, z), (r, p, w) = shape.xyz, shape.rpy
    origin = f'<origin xyz="{x:.5f} {y:.5f} {z:.5f}" rpy="{r:.6f} {p:.6f} {w:.6f}"/>'
    if shape.kind == "capsule":
        geometry = f'<capsule radius="{shape.size_m[0]:.5f}" length="{shape.size_m[1]:.5f}"/>'
    else:
        geometry = '<box size="{:.4f} {:.4f} {:.4f}"/>'.format(*shape.size_m)
    colour = " ".join(f"{c:.3f}" for c in rgba)
    return (
        f'<visual>{origin}<geometry>{geometry}</geometry><material name="{shape.part}"><color rgba="{colour}"/>'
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


def hand_urdf(geometry: HandGeometry = ADULT_HAND, rgba=SKIN_RGBA, forearm_rgba=None) -> str:
    """The URDF text of the hand: palm base link, forearm, five three-segment fingers.

    Args:
        geometry: the hand's dimensions.
        rgba: skin colour.
        forearm_rgba: colour of the forearm (a sleeve); the skin colour when None.
    """
    g = geometry
    bodies: dict[str, str] = {}
    for shape in hand_shapes(g):
        colour = forearm_rgba if shape.part == "forearm" and forearm_rgba is not None else rgba
        bodies[shape.link] = bodies.get(shape.link, "") + _solid(shape, colour)
    parts = [_link("palm", bodies["palm"], mass=0.3)]
    # Forearm behind the wrist (two wrist joints), tapering is not modelled.
    parts.append(_link("wrist_link"))
    parts.append(_link("forearm", bodies["forearm"], 1.0))
    parts.append(_joint("wrist_flex", "palm", "wrist_link", axis=(0, 1, 0), limits=g.wrist_limits[0]))
    parts.append(_joint("wrist_deviation", "wrist_link", "forearm", axis=(0, 0, 1), limits=g.wrist_limits[1]))
    for f in g.fingers:
        j_abd, j_flex, j_mid, j_dist = f.joint_names
        seg = (f"{f.name}_proximal", f"{f.name}_middle", f"{f.name}_distal")
        l0, l1, l2 = f.lengths_m
        parts.append(_link(f"{f.name}_base"))
        for s in seg:
            parts.append(_link(s, bodies[s]))
        parts.append(_link(f"{f.name}_tip"))
        parts.append(_joint(j_abd, "palm", f"{f.name}_base", f.base_xyz_m, f.base_rpy, (0, 0, 1), f.limits[0]))
        parts.append(_joint(j_flex, f"{f.name}_base", seg[0], axis=(0, 1, 0), limits=f.limits[1]))
        parts.append(_joint(j_mid, seg[0], seg[1], (l0, 0, 0), axis=(0, 1, 0), limits=f.limits[2]))
        parts.append(_joint(j_dist, seg[1], seg[2], (l1, 0, 0), axis=(0, 1, 0), limits=f.limits[3]))
        parts.append(_joint(f"{f.name}_tip_joint", seg[2], f"{f.name}_tip", (l2, 0, 0)))
    text = '<robot name="human_hand">' + "".join(parts) + "</robot>"
    # One element per line: PyBullet's XML reader rejects very long lines.
    return '<?xml version="1.0"?>\n' + text.replace("><", ">\n<") + "\n"
