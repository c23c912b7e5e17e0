"""A triangle mesh of a posed hand: its solids (capsules, palm box) tessellated, for records and viewers.

The solids overlap at the joints; the mesh is their plain concatenation (no boolean union),
which is what a viewer or a distance query needs. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from demograsp.hand.model import HandGeometry, link_poses
from demograsp.hand.shapes import hand_shapes

__all__ = ["hand_mesh", "hand_sdf", "capsule_mesh", "box_mesh"]


def capsule_mesh(a, b, radius: float, segments: int = 12, cap_rings: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A closed capsule around the segment ``a``-``b`` (metres): vertices (V, 3), faces (F, 3) int."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    axis = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    # Rings from the pole at a (polar angle pi) to the pole at b (0): caps plus the cylinder.
    polar = np.concatenate(
        [np.linspace(np.pi, np.pi / 2, cap_rings + 1)[1:], np.linspace(np.pi / 2, 0.0, cap_rings + 1)[:-1]]
    )
    centre_of = np.repeat([0.0, 1.0], cap_rings)  # a-side cap rings, then b-side cap rings
    phi = np.arange(segments) * (2 * np.pi / segments)
    ring_dirs = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    vertices = [a - radius * axis]
    for k, theta in enumerate(polar):
        centre = a + centre_of[k] * length * axis
        vertices.extend(centre + radius * (np.cos(theta) * axis + np.sin(theta) * ring_dirs))
    vertices.append(b + radius * axis)
    vertices = np.asarray(vertices)
    faces = []
    n_rings = len(polar)
    for j in range(segments):  # fan at the a pole
        faces.append((0, 1 + (j + 1) % segments, 1 + j))
    for k in range(n_rings - 1):
        r0, r1 = 1 + k * segments, 1 + (k + 1) * segments
        for j in range(segments):
            j1 = (j + 1) % segments
            faces.append((r0 + j, r0 + j1, r1 + j))
            faces.append((r0 + j1, r1 + j1, r1 + j))
    top, last = len(vertices) - 1, 1 + (n_rings - 1) * segments
    for j in range(segments):
        faces.append((top, last + j, last + (j + 1) % segments))
    return vertices, np.asarray(faces, dtype=np.int64)


def box_mesh(T_ref_box: np.ndarray, size_m) -> tuple[np.ndarray, np.ndarray]:
    """A box of full extents ``size_m`` at the frame ``T_ref_box``: 8 vertices, 12 triangles."""
    half = np.asarray(size_m, dtype=float) / 2.0
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * half
    vertices = corners @ T_ref_box[:3, :3].T + T_ref_box[:3, 3]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [f for q in quads for f in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    return vertices, np.asarray(faces, dtype=np.int64)


def hand_mesh(
    geometry: HandGeometry, q: dict[str, float], T_ref_hand: np.ndarray | None = None, segments: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """The posed hand's solids as one triangle mesh in the ``ref`` frame.

    Args:
        geometry: the hand's dimensions.
        q: joint angles (radians; clipped to the limits as in :func:`link_poses`).
        T_ref_hand: the hand (wrist) frame in ``ref``; identity when None.
        segments: points around each capsule.

    Returns:
        vertices (V, 3) metres, faces (F, 3) vertex indices (counter-clockwise seen from outside).
    """
    poses = link_poses(geometry, q, T_ref_hand)
    all_vertices, all_faces, offset = [], [], 0
    for shape in hand_shapes(geometry):
        T = poses[shape.link]
        if shape.kind == "capsule":
            a, b = shape.segment_in_link()
            v, f = capsule_mesh(T[:3, :3] @ a + T[:3, 3], T[:3, :3] @ b + T[:3, 3], shape.size_m[0], segments)
        else:
            v, f = box_mesh(T @ shape.T_link_shape, shape.size_m)
        all_vertices.append(v)
        all_faces.append(f + offset)
        offset += len(v)
    return np.concatenate(all_vertices), np.concatenate(all_faces)


def hand_sdf(
    geometry: HandGeometry, q: dict[str, float], points: np.ndarray, T_ref_hand: np.ndarray | None = None
) -> np.ndarray:
    """(N,) signed distance (metres) of ``points`` (N, 3, ``ref`` frame) to the posed hand: negative inside.

    The hand is the union of the solids :func:`hand_mesh` tessellates (the minimum over them).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    poses = link_poses(geometry, q, T_ref_hand)
    best = np.full(len(points), np.inf)
    for shape in hand_shapes(geometry):
        T = poses[shape.link]
        if shape.kind == "capsule":
            a, b = (T[:3, :3] @ e + T[:3, 3] for e in shape.segment_in_link())
            ab = b - a
            u = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            d = np.linalg.norm(points - (a + u[:, None] * ab), axis=1) - shape.size_m[0]
        else:
            T_box = T @ shape.T_link_shape
            local = (points - T_box[:3, 3]) @ T_box[:3, :3]
            excess = np.abs(local) - np.asarray(shape.size_m) / 2.0
            d = np.linalg.norm(np.maximum(excess, 0.0), axis=1) + np.minimum(excess.max(axis=1), 0.0)
        best = np.minimum(best, d)
    return best
