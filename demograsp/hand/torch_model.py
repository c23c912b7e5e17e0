"""A differentiable (PyTorch) copy of the hand model: kinematics, solids, distances, surface samples.

The same hand as :mod:`demograsp.hand.model` and :mod:`demograsp.hand.shapes`, batched over
``B`` hypotheses so that a fit can optimise several of them at once with autograd:

* parameters: the hand pose ``T_ref_hand`` (rotation ``R`` (B, 3, 3) and translation
  ``t`` (B, 3), metres), the 22 joint angles ``q`` (B, 22, radians, :func:`joint_names`
  order) and the shape: overall ``scale`` (B,) and per-finger length factors
  ``finger_factor`` (B, 5, FINGER_NAMES order), so that a hand is
  ``template.scaled(scale, {finger: factor})``;
* :meth:`TorchHand.forward`: every link frame, the 21 keypoints and the solids (capsules
  as segment end points + radius, the palm box as a frame + half extents) in ``ref``;
* :func:`capsule_sdf`, :func:`box_sdf`, :meth:`HandSolids.sdf`: signed distances (metres,
  negative inside) from points to each solid and to the hand (their union);
* :meth:`HandSolids.surface_samples`: points on every solid's surface at fixed parametric
  coordinates, so they move differentiably with the parameters.

Unlike :func:`demograsp.hand.model.link_poses`, joint angles are not clipped to their limits
here (a fit keeps them inside with a soft barrier). Pure torch + numpy, no simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from demograsp.geometry import rpy_matrix
from demograsp.hand.model import ADULT_HAND, FINGER_NAMES, HandGeometry, joint_limits, joint_names
from demograsp.hand.shapes import hand_shapes

__all__ = [
    "TorchHand",
    "HandState",
    "HandSolids",
    "SurfaceSamples",
    "capsule_sdf",
    "box_sdf",
    "rodrigues",
]

_EPS = 1e-9


def rodrigues(omega: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) of axis-angle vectors (..., 3) (radians), smooth at 0."""
    theta2 = (omega * omega).sum(-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2 + 1e-12)
    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*omega.shape[:-1], 3, 3)
    small = theta2 < 1e-8
    # sin(t)/t and (1 - cos t)/t^2, with their Taylor series near 0
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / (theta2 + 1e-12))
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand_as(K)
    return eye + a * K + b * (K @ K)


def _axis_rotation(angle: torch.Tensor, axis: str) -> torch.Tensor:
    """4x4 rotations (..., 4, 4) about the frame's own y or z axis by ``angle`` (...)."""
    c, s = torch.cos(angle), torch.sin(angle)
    one, zero = torch.ones_like(angle), torch.zeros_like(angle)
    if axis == "y":
        rows = [c, zero, s, zero, zero, one, zero, zero, -s, zero, c, zero]
    else:
        rows = [c, -s, zero, zero, s, c, zero, zero, zero, zero, one, zero]
    rows += [zero, zero, zero, one]
    return torch.stack(rows, dim=-1).reshape(*angle.shape, 4, 4)


def _translate_x(dx: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """``T @ translation((dx, 0, 0))`` for frames T (..., 4, 4) and offsets dx (...)."""
    out = T.clone()
    out[..., :3, 3] = T[..., :3, 3] + dx[..., None] * T[..., :3, 0]
    return out


def capsule_sdf(points: torch.Tensor, a: torch.Tensor, b: torch.Tensor, radius: torch.Tensor) -> torch.Tensor:
    """Signed distance (m) from points to capsules: distance to the segment ``a``-``b`` minus the radius.

    Args:
        points: (B, N, 3) in the frame of the capsules.
        a, b: (B, C, 3) segment end points (the centres of the two hemispherical caps).
        radius: (B, C) radii.

    Returns:
        (B, N, C): negative inside the capsule.
    """
    ab = b - a  # (B, C, 3)
    ap = points[:, :, None, :] - a[:, None, :, :]  # (B, N, C, 3)
    u = ((ap * ab[:, None]).sum(-1) / ((ab * ab).sum(-1)[:, None] + _EPS)).clamp(0.0, 1.0)
    d = ap - u[..., None] * ab[:, None]
    return torch.sqrt((d * d).sum(-1) + 1e-12) - radius[:, None, :]


def box_sdf(points: torch.Tensor, T_ref_box: torch.Tensor, half_extent: torch.Tensor) -> torch.Tensor:
    """Signed distance (m) from points to oriented boxes (exact outside and inside).

    Args:
        points: (B, N, 3) in the ``ref`` frame.
        T_ref_box: (B, 4, 4) the box frame (centre, axes along its edges).
        half_extent: (B, 3) half sizes along the box axes.

    Returns:
        (B, N).
    """
    R, c = T_ref_box[:, :3, :3], T_ref_box[:, :3, 3]
    local = (points - c[:, None, :]) @ R  # rows: R^T (p - c)
    q = local.abs() - half_extent[:, None, :]
    outside = torch.sqrt((q.clamp(min=0.0) ** 2).sum(-1) + 1e-12) - 1e-6
    inside = q.max(dim=-1).values.clamp(max=0.0)
    return outside.clamp(min=0.0) + inside


@lru_cache(maxsize=16)
def _sample_template(per_capsule: tuple[int, int], per_box_edge: int, dtype: torch.dtype):
    """Fixed parametric sample coordinates: capsule (axial u, direction) and box face points."""
    n_u, n_t = per_capsule
    u_c = torch.linspace(0.0, 1.0, n_u, dtype=dtype)
    th = torch.arange(n_t, dtype=dtype) * (2 * math.pi / n_t)
    uu, tt = torch.meshgrid(u_c, th, indexing="ij")
    radial = torch.stack([torch.zeros_like(tt), torch.cos(tt), torch.sin(tt)], -1)  # (axis, e1, e2)
    h = math.sqrt(0.5)
    ring45 = torch.stack([torch.full_like(th, h), torch.cos(th) * h, torch.sin(th) * h], -1)
    cap_dirs = torch.cat([ring45, torch.tensor([[1.0, 0.0, 0.0]], dtype=dtype)])  # far (u = 1) cap
    n_cap = len(cap_dirs)
    u_all = torch.cat([uu.reshape(-1), torch.ones(n_cap, dtype=dtype), torch.zeros(n_cap, dtype=dtype)])
    mirror = torch.tensor([-1.0, 1.0, 1.0], dtype=dtype)
    d_all = torch.cat([radial.reshape(-1, 3), cap_dirs, cap_dirs * mirror])
    is_tip = np.concatenate([np.zeros(n_u * n_t, bool), np.ones(n_cap, bool), np.zeros(n_cap, bool)])
    g = torch.linspace(-1.0, 1.0, per_box_edge, dtype=dtype)
    ga, gb = (x.reshape(-1) for x in torch.meshgrid(g, g, indexing="ij"))
    faces, face_normals = [], []
    for k in range(3):
        others = [i for i in range(3) if i != k]
        for sign in (-1.0, 1.0):
            coords = [None, None, None]
            coords[k] = torch.full_like(ga, sign)
            coords[others[0]], coords[others[1]] = ga, gb
            faces.append(torch.stack(coords, -1))
            n = torch.zeros(len(ga), 3, dtype=dtype)
            n[:, k] = sign
            face_normals.append(n)
    return u_all, d_all, is_tip, torch.cat(faces), torch.cat(face_normals)


@lru_cache(maxsize=16)
def _sample_labels(n_box: int, per_capsule: tuple[int, int], parts: tuple[str, ...], links: tuple[str, ...]):
    """Per-sample solid index, part name and fingertip flag (shared arrays: do not modify)."""
    is_tip = _sample_template(per_capsule, 2, torch.float32)[2]
    per_capsule = len(is_tip)
    solid = np.concatenate([np.zeros(n_box, int), np.repeat(np.arange(1, len(parts) + 1), per_capsule)])
    part = np.array(["palm"] * n_box + [p for p in parts for _ in range(per_capsule)])
    distal = np.array([link.endswith("_distal") for link in links])
    tip = np.concatenate([np.zeros(n_box, bool), (distal[:, None] & is_tip[None, :]).reshape(-1)])
    return solid, part, tip


@dataclass
class SurfaceSamples:
    """Points on the hand's solids, in the ``ref`` frame.

    Attributes:
        points: (B, S, 3) metres.
        normals: (B, S, 3) outward unit normals of the solid each point lies on.
        solid: (S,) index of that solid (0 the palm box, then :attr:`HandSolids.capsule_parts` + 1).
        part: (S,) part name per sample ("palm", "forearm" or a finger name).
        tip: (S,) True for samples on a fingertip cap (the distal capsule's far hemisphere).
    """

    points: torch.Tensor
    normals: torch.Tensor
    solid: np.ndarray
    part: np.ndarray
    tip: np.ndarray


@dataclass
class HandSolids:
    """The hand's solids for B hypotheses, in the ``ref`` frame.

    Attributes:
        capsule_a, capsule_b: (B, C, 3) capsule segment end points (cap centres), metres.
        capsule_radius: (B, C).
        capsule_parts: part name of each capsule (thenar = "palm", forearm, finger segments).
        capsule_links: link name of each capsule.
        T_ref_box: (B, 4, 4) the palm box frame; box_half: (B, 3) its half extents.
    """

    capsule_a: torch.Tensor
    capsule_b: torch.Tensor
    capsule_radius: torch.Tensor
    capsule_parts: tuple[str, ...]
    capsule_links: tuple[str, ...]
    T_ref_box: torch.Tensor
    box_half: torch.Tensor

    def solid_sdf(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 1 + C) signed distances to the palm box, then every capsule."""
        box = box_sdf(points, self.T_ref_box, self.box_half)
        caps = capsule_sdf(points, self.capsule_a, self.capsule_b, self.capsule_radius)
        return torch.cat([box[..., None], caps], dim=-1)

    def sdf(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N) signed distance to the hand (the union of its solids: the minimum), metres."""
        return self.solid_sdf(points).min(dim=-1).values

    def nearest_capsules(self, points: torch.Tensor, k: int = 2) -> torch.Tensor:
        """(B, N, k) indices of the k capsules with the smallest signed distance to each point."""
        caps = capsule_sdf(points, self.capsule_a, self.capsule_b, self.capsule_radius)
        return caps.topk(min(k, caps.shape[-1]), dim=-1, largest=False).indices

    def sdf_near(self, points: torch.Tensor, capsule_index: torch.Tensor) -> torch.Tensor:
        """(B, N) signed distance to the hand over the palm box and the given capsules per point.

        Equals :meth:`sdf` when ``capsule_index`` (B, N, k) holds each point's nearest capsules
        (:meth:`nearest_capsules`); much cheaper than testing every capsule.
        """
        B, N, K = capsule_index.shape
        flat = capsule_index.reshape(B, N * K)

        def pick(x):  # (B, C, 3) -> (B, N, K, 3)
            return x.gather(1, flat[..., None].expand(-1, -1, 3)).reshape(B, N, K, 3)

        a, b = pick(self.capsule_a), pick(self.capsule_b)
        r = self.capsule_radius.gather(1, flat).reshape(B, N, K)
        ab = b - a
        ap = points[:, :, None, :] - a
        u = ((ap * ab).sum(-1) / ((ab * ab).sum(-1) + _EPS)).clamp(0.0, 1.0)
        d = ap - u[..., None] * ab
        caps = torch.sqrt((d * d).sum(-1) + 1e-12) - r
        box = box_sdf(points, self.T_ref_box, self.box_half)
        return torch.minimum(box, caps.min(dim=-1).values)

    def surface_samples(self, per_capsule: tuple[int, int] = (6, 8), per_box_edge: int = 6) -> SurfaceSamples:
        """Points on every solid's surface (B, S, 3), at fixed parametric coordinates.

        Args:
            per_capsule: (rings along the cylinder, points per ring); each cap adds one
                ring at 45 degrees and its pole.
            per_box_edge: grid points along each box edge on every face.
        """
        u_all, d_all, _, unit, n_local = _sample_template(tuple(per_capsule), per_box_edge, self.capsule_a.dtype)
        # Orthonormal frame per capsule: axis, e1, e2 (e1 from a fixed helper, continuous in the pose).
        ab = self.capsule_b - self.capsule_a
        axis = ab / (ab.norm(dim=-1, keepdim=True) + _EPS)
        helper = torch.zeros_like(axis)
        helper[..., 2] = 1.0
        alt = torch.zeros_like(axis)
        alt[..., 1] = 1.0
        helper = torch.where(axis[..., 2:].abs() > 0.9, alt, helper)
        e1 = torch.cross(axis, helper, dim=-1)
        e1 = e1 / (e1.norm(dim=-1, keepdim=True) + _EPS)
        e2 = torch.cross(axis, e1, dim=-1)
        d = d_all[None, None]  # (1, 1, K, 3): components along (axis, e1, e2)
        normals_c = d[..., 0:1] * axis[:, :, None] + d[..., 1:2] * e1[:, :, None] + d[..., 2:3] * e2[:, :, None]
        centres = self.capsule_a[:, :, None] + u_all[None, None, :, None] * ab[:, :, None]
        points_c = centres + self.capsule_radius[:, :, None, None] * normals_c
        B, C, K = points_c.shape[:3]
        # Box: a grid on each of the six faces (corners shared are harmless).
        R, c = self.T_ref_box[:, :3, :3], self.T_ref_box[:, :3, 3]
        local = unit[None] * self.box_half[:, None, :]  # (B, F, 3)
        points_b = (local[:, :, None, :] * R[:, None]).sum(-1) + c[:, None, :]
        normals_b = (n_local[None, :, None, :] * R[:, None]).sum(-1)
        points = torch.cat([points_b, points_c.reshape(B, C * K, 3)], dim=1)
        normals = torch.cat([normals_b, normals_c.reshape(B, C * K, 3)], dim=1)
        solid, part, tip = _sample_labels(len(unit), tuple(per_capsule), self.capsule_parts, self.capsule_links)
        return SurfaceSamples(points, normals, solid, part, tip)


@dataclass
class HandState:
    """The output of :meth:`TorchHand.forward` for B hypotheses (everything in the ``ref`` frame).

    Attributes:
        links: link name -> (B, 4, 4) ``T_ref_link``.
        keypoints: (B, 21, 3) KEYPOINT_NAMES order, metres.
        solids: the hand's solids.
    """

    links: dict[str, torch.Tensor]
    keypoints: torch.Tensor
    solids: HandSolids


class TorchHand:
    """The hand of ``template`` as a batched differentiable function of pose, joints and shape.

    A hypothesis with ``scale`` s and ``finger_factor`` f is exactly
    ``template.scaled(s, dict(zip(FINGER_NAMES, f)))`` of :mod:`demograsp.hand.model`.

    Args:
        template: the hand at scale 1 (default the adult hand).
        dtype: torch dtype of every output (float64 for exact comparisons, float32 to fit fast).
    """

    def __init__(self, template: HandGeometry = ADULT_HAND, dtype: torch.dtype = torch.float32):
        if tuple(f.name for f in template.fingers) != FINGER_NAMES:
            raise ValueError(f"template fingers must be {FINGER_NAMES} in that order")
        self.template = template
        self.dtype = dtype
        self.joint_names = joint_names(template)
        limits = joint_limits(template)
        self.lower = torch.tensor([limits[j][0] for j in self.joint_names], dtype=dtype)
        self.upper = torch.tensor([limits[j][1] for j in self.joint_names], dtype=dtype)

        def t(x):
            return torch.as_tensor(np.asarray(x, dtype=float), dtype=dtype)

        fingers = template.fingers
        self._base_xyz = t([f.base_xyz_m for f in fingers])  # (5, 3), scales with s
        R_base = np.stack([rpy_matrix(f.base_rpy) for f in fingers])
        self._R_base = t(R_base)
        self._lengths = t([f.lengths_m for f in fingers])  # (5, 3), scale with s * f
        self._radii = t([f.radii_m for f in fingers])  # (5, 3), scale with s
        # Palm and forearm solids at scale 1 (every number scales with s, see shapes.hand_shapes).
        shapes = hand_shapes(template)
        box = shapes[0]
        self._box_centre = t(box.xyz)
        self._box_R = t(box.T_link_shape[:3, :3])
        self._box_half = t(box.size_m) / 2.0
        thenar, forearm = shapes[1], shapes[2]
        self._thenar = tuple(t(v) for v in thenar.segment_in_link()) + (float(thenar.size_m[0]),)
        self._forearm = tuple(t(v) for v in forearm.segment_in_link()) + (float(forearm.size_m[0]),)
        # Distal capsules end one radius short of the tip (their cap ends at the tip point).
        distal_lengths = np.array([s.size_m[1] for s in shapes[3:]][2::3])
        expected = np.array([f.lengths_m[2] - f.radii_m[2] for f in fingers])
        if not np.allclose(distal_lengths, expected, atol=1e-6):
            raise ValueError("hand_shapes distal capsules no longer end one radius short of the tip")
        self.capsule_parts = ("palm", "forearm") + tuple(f.name for f in fingers for _ in range(3))
        self.capsule_links = ("palm", "forearm") + tuple(
            f"{f.name}_{seg}" for f in fingers for seg in ("proximal", "middle", "distal")
        )

    def q_tensor(self, q: dict[str, float], batch: int = 1) -> torch.Tensor:
        """Joint angles (batch, 22) from a dict (missing joints 0)."""
        row = torch.tensor([float(q.get(name, 0.0)) for name in self.joint_names], dtype=self.dtype)
        return row.expand(batch, -1).clone()

    def geometry(self, scale: float, finger_factor) -> HandGeometry:
        """The numpy model's geometry of one hypothesis."""
        factors = {name: float(v) for name, v in zip(FINGER_NAMES, np.asarray(finger_factor, dtype=float))}
        return self.template.scaled(float(scale), factors)

    def forward(
        self,
        R: torch.Tensor,
        t: torch.Tensor,
        q: torch.Tensor,
        scale: torch.Tensor,
        finger_factor: torch.Tensor,
    ) -> HandState:
        """Link frames, keypoints and solids of B hypotheses in the ``ref`` frame.

        Args:
            R: (B, 3, 3) rotation of ``T_ref_hand``.
            t: (B, 3) wrist position in ``ref``, metres.
            q: (B, 22) joint angles, :attr:`joint_names` order, radians (not clipped).
            scale: (B,) overall scale.
            finger_factor: (B, 5) finger length factors, FINGER_NAMES order.
        """
        B = R.shape[0]
        T0 = torch.zeros(B, 4, 4, dtype=R.dtype, device=R.device)
        T0[:, :3, :3] = R
        T0[:, :3, 3] = t
        T0[:, 3, 3] = 1.0
        links = {"palm": T0}
        links["wrist_link"] = T0 @ _axis_rotation(q[:, 0], "y")
        links["forearm"] = links["wrist_link"] @ _axis_rotation(q[:, 1], "z")
        qf = q[:, 2:].reshape(B, 5, 4)
        s = scale[:, None, None]
        T_base = torch.zeros(B, 5, 4, 4, dtype=R.dtype, device=R.device)
        T_base[:, :, :3, :3] = self._R_base
        T_base[:, :, :3, 3] = s * self._base_xyz
        T_base[:, :, 3, 3] = 1.0
        lengths = s * finger_factor[:, :, None] * self._lengths  # (B, 5, 3)
        radii = s * self._radii
        base = T0[:, None] @ T_base @ _axis_rotation(qf[..., 0], "z")
        proximal = base @ _axis_rotation(qf[..., 1], "y")
        middle = _translate_x(lengths[..., 0], proximal) @ _axis_rotation(qf[..., 2], "y")
        distal = _translate_x(lengths[..., 1], middle) @ _axis_rotation(qf[..., 3], "y")
        tip = _translate_x(lengths[..., 2], distal)
        for k, name in enumerate(FINGER_NAMES):
            links[f"{name}_base"] = base[:, k]
            links[f"{name}_proximal"] = proximal[:, k]
            links[f"{name}_middle"] = middle[:, k]
            links[f"{name}_distal"] = distal[:, k]
            links[f"{name}_tip"] = tip[:, k]
        per_finger = torch.stack([base, middle, distal, tip], dim=2)[..., :3, 3]  # (B, 5, 4, 3)
        keypoints = torch.cat([t[:, None], per_finger.reshape(B, 20, 3)], dim=1)

        def to_ref(T, p_link):  # (B, 4, 4), (3,) or (B, 3) -> (B, 3)
            return (T[:, :3, :3] @ p_link.expand(B, 3)[..., None])[..., 0] + T[:, :3, 3]

        sv = scale[:, None]
        caps_a = [to_ref(T0, sv * self._thenar[0]), to_ref(links["forearm"], sv * self._forearm[0])]
        caps_b = [to_ref(T0, sv * self._thenar[1]), to_ref(links["forearm"], sv * self._forearm[1])]
        caps_r = [scale * self._thenar[2], scale * self._forearm[2]]
        seg_frames = torch.stack([proximal, middle, distal], dim=2)  # (B, 5, 3, 4, 4)
        seg_len = torch.cat([lengths[..., :2], (lengths[..., 2] - radii[..., 2])[..., None]], dim=-1)
        seg_len = seg_len.clamp(min=1e-4)
        a = seg_frames[..., :3, 3]
        b = a + seg_len[..., None] * seg_frames[..., :3, 0]
        capsule_a = torch.cat([torch.stack(caps_a, 1), a.reshape(B, 15, 3)], dim=1)
        capsule_b = torch.cat([torch.stack(caps_b, 1), b.reshape(B, 15, 3)], dim=1)
        capsule_r = torch.cat([torch.stack(caps_r, 1), radii.reshape(B, 15)], dim=1)
        T_box = torch.zeros(B, 4, 4, dtype=R.dtype, device=R.device)
        T_box[:, :3, :3] = R @ self._box_R
        T_box[:, :3, 3] = to_ref(T0, sv * self._box_centre)
        T_box[:, 3, 3] = 1.0
        solids = HandSolids(
            capsule_a, capsule_b, capsule_r, self.capsule_parts, self.capsule_links, T_box, sv * self._box_half
        )
        return HandState(links, keypoints, solids)
