"""Stage: fit the articulated hand to the fused hand surface (paper: MANO + ICP; here our own hand).

``fit_hand(observation, config) -> HandFit`` finds the hand pose ``T_model_hand``, the 22
joint angles and the shape (overall scale, finger length factors) of the hand model of
:mod:`demograsp.hand` that best explains the hand points fused from a demonstration, the
hand masks of a few keyframes and the object it holds. Everything is in the *model frame*
(the camera frame of the demonstration's first frame), metres and radians.

Method (after the paper's ICP refinement of a MANO hand, with the contact and collision
terms of Hasson et al. 2019), all in one batch of hypotheses, by torch autograd and Adam:

1. Initialisations: the hand's distal axis from the forearm side of the hand points (those
   far from the object) to the side near the object, plus variants tilted 26 degrees, each
   at eight rolls about it (both palm senses included): 40 hypotheses at the natural grasp
   posture and adult size, each moved so the model's part the cut keeps sits on the points.
2. Coarse stage, all of them: pose and scale on data, coverage, silhouette and shape terms.
3. Middle stage, the best twelve with distinct rotations: joints and finger lengths free too,
   every term (below), still on a subset of the points.
4. Finger re-curling: for the best, each finger's alternative curls (open, closed) are tried
   briefly; fingers whose alternative scores better are switched (a copy).
5. Fine stage, the best six (and the re-curled copy): every term on all points, the data
   kernel's scale shrinking from wide to sharp and the step sizes decaying.
6. Final re-curling: the fine stage's winner's alternative curls are tried once more, on all
   the points; where a finger's beats it, the winner and the re-curled copy both run a few
   more steps, and the lowest loss wins (:func:`_final_recurl`).
7. The hypothesis with the lowest final loss wins.

Terms (per hypothesis; weights in :class:`HandFitConfig`):

* data: hand points to the model surface (analytic capsule/box distances), Cauchy-robust;
* coverage: model surface samples that should be visible to the nearest hand point facing
  the same way, truncated; samples near the object (hidden in the grasp), in crevices
  between fingers and on the forearm beyond the pipeline's cut are left out;
* silhouette: samples projected into each keyframe, the distance transform of its hand-or-
  object mask (the object may hide the hand) read with ``grid_sample``, in metres;
* joint limits (soft barrier), a weak pull to a natural grasp posture and a stronger one on
  finger spread; shape: hand length within bounds, finger length factors near 1;
* no-penetration: samples behind the planes of their nearest object points (the object's
  signed distance from points + normals, trusted within 1 cm and a cone about the normal);
* contact: fingertips whose surface ends within a few mm of the object pulled onto it (only
  tips whose centre is in front of the object's planes: object points on the tip's own
  surface, hand the segmenter called object, would read as a tip deep inside).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, field_validator

from demograsp.camera import CameraIntrinsics
from demograsp.config import Section
from demograsp.errors import InputError
from demograsp.geometry import is_rigid_transform
from demograsp.hand import ADULT_HAND, FINGER_NAMES, HandGeometry, forward_kinematics, hand_length_m, joint_limits

__all__ = ["HandFitConfig", "HandObservation", "Silhouette", "HandFit", "InitDiagnostics", "fit_hand"]

_NATURAL_POSTURE = {
    # A relaxed medium-wrap grasp (radians): fingers half curled, thumb opposed.
    "wrist_flex": 0.0,
    "wrist_deviation": 0.0,
    "thumb_cmc_abd": 0.4,
    "thumb_cmc_flex": 0.1,
    "thumb_mcp": 0.3,
    "thumb_ip": 0.5,
    **{f"{f}_mcp_abd": a for f, a in zip(FINGER_NAMES[1:], (0.05, 0.0, -0.05, -0.12))},
    **{f"{f}_mcp_flex": 0.6 for f in FINGER_NAMES[1:]},
    **{f"{f}_pip": 0.7 for f in FINGER_NAMES[1:]},
    **{f"{f}_dip": 0.5 for f in FINGER_NAMES[1:]},
}


class HandFitConfig(Section):
    """Tuning of the hand fit (metres, radians; weights multiply terms in m^2, rad^2).

    Attributes:
        threads: torch intra-op threads.
        seed: seeds the subsampling of the hand points and the samples of the fitted surface
            that :func:`on_hand_surface` compares with.
        max_hand_points: hand points used beyond: a subset drawn by each point's position
            (a hash of its millimetre cell), so a point's place in the list does not decide
            whether it is used (see :func:`_stable_subset`).
        min_hand_points: fewer hand points are refused (InputError).
        min_object_points: fewer object points are refused.
        far_from_object_m: hand points farther than this from the object are the forearm
            side, whose centroid gives the hand's distal axis for the initialisations.
        init_tilts_rad: tilts of the distal axis tried (0 = the axis itself); each tilt but 0
            is taken in ``init_tilt_directions`` directions.
        init_tilt_directions: directions per non-zero tilt.
        init_rolls: rolls about the axis per direction (evenly spaced over a full turn).
        middle_keep: hypotheses carried from the coarse to the middle stage.
        keep: hypotheses carried from the middle to the fine stage.
        distinct_rad: hypotheses carried on differ by at least this rotation (best first;
            filled up with the best of the rest when fewer differ).
        coarse_iterations, middle_iterations, fine_iterations: Adam steps of each stage.
        variant_iterations: Adam steps of the finger re-curling trial (:func:`_finger_variants`).
        final_recurl_iterations: steps of the fine stage's winner and its re-curled copy after
            the final re-curling trial (:func:`_final_recurl`; 0: no final trial).
        finger_curls: alternative (MCP, PIP, DIP) flexions tried for each long finger.
        thumb_curls: alternative (CMC abduction, CMC flexion, MCP, IP) tried for the thumb.
            An alternative of fewer values sets the finger's last joints only, the others
            keep the hypothesis's: (0.0, 0.05) straightens the thumb's MCP and IP where it
            lies (a thumb fitted curled into the object's shadow, its straight surface seen
            beside it). On 15 demonstrations of validation training shapes it changed four
            fits: a thumb 71 -> 17 mm off (its index 13 -> 10 mm), two by under 1 mm at each
            tip, and a big box's, 5-10 cm off either way (``benchmarks/hand_fit_taught_bench.py``).
        coarse_points: hand points used in the coarse stage.
        coarse_samples: (rings, points per ring) and box grid of the coarse stage's samples.
        init_forearm_m: the forearm this far behind the wrist counts as seen when centring
            an initialisation on the points.
        lr_rotation, lr_translation_m, lr_joints, lr_scale, lr_finger: Adam step sizes
            (rotation as axis-angle increments, scale as its logarithm).
        lr_decay: the fine stage's step sizes fall geometrically to this fraction.
        correspondence_every: nearest-neighbour correspondences (coverage, object) are
            refreshed every this many fine steps.
        samples_per_capsule: (rings, points per ring) of the model surface samples.
        samples_per_box_edge: grid per palm-box face edge.
        robust_m: scale of the Cauchy kernel of the data term at the end of the fine stage.
        robust_start_m: its scale in the coarse and middle stages, from which the fine stage
            shrinks it geometrically (far points pull harder early on: faster convergence).
        coverage_truncate_m: coverage distances are capped here (unseen parts pull little).
        coverage_clearance_m: samples this close to the object count as occluded.
        crevice_m: samples from which a step this long along the normal ends inside another
            solid (the sides of neighbouring fingers) count as occluded.
        coverage_forearm_m: forearm samples farther than this from the object are beyond
            the cut of the hand points and get no coverage term.
        silhouette_truncate_m: silhouette distances (pixels times depth / focal) capped here.
        penetration_radius_m: object signed distances are trusted this far from an object point.
        object_lateral_m: see :func:`_trusted` (a point's offset from the normal line of its
            nearest object point up to which that point's plane is trusted).
        object_tolerance_m: penetration and contact gaps up to this are not penalised (the
            noise of the fused object surface).
        object_neighbours: object points whose planes give a point's signed distance (the
            largest of them: see :func:`_object_sdf`).
        contact_m: fingertips whose surface ends within this of the object are pulled onto it.
        hand_length_range_m: the shape prior's bounds on the hand length (wrist to middle tip).
        finger_factor_range: bounds on the finger length factors.
        natural_posture: the posture the joints start at and are weakly pulled to.
        w_*: weights of the terms.
        strip_radius_m: object points this close to the fitted hand's surface whose normal
            faces the hand surface's way are hand the segmenter called object, and are
            removed from the object (:func:`on_hand_surface`; 0: none are).
        strip_min_cos: the cosine between the two normals above which they face the same way.
        strip_spacing_m: spacing of the samples of the fitted hand's surface used for it.
        completion_clearance_m: completed surface closer than this to the fitted hand (or
            inside it) is dropped: the object is not where the hand was (the network, seeing
            the hand's shadow as unknown, often fills it).
    """

    threads: int = 1
    seed: int = 0
    max_hand_points: int = Field(1500, ge=50)
    min_hand_points: int = Field(30, ge=1)
    min_object_points: int = Field(10, ge=1)
    far_from_object_m: float = 0.07
    init_tilts_rad: tuple[float, ...] = (0.0, 0.45)
    init_tilt_directions: int = 4
    init_rolls: int = 8
    middle_keep: int = 12
    keep: int = 6
    distinct_rad: float = 0.5
    coarse_iterations: int = 30
    middle_iterations: int = 40
    fine_iterations: int = 100
    variant_iterations: int = 25
    final_recurl_iterations: int = Field(30, ge=0)
    finger_curls: tuple[tuple[float, ...], ...] = ((0.1, 0.1, 0.1), (1.1, 1.6, 1.0))
    thumb_curls: tuple[tuple[float, ...], ...] = ((-0.2, -0.2, 0.0, 0.1), (1.0, 0.5, 0.6, 1.3), (0.0, 0.05))
    coarse_points: int = 300
    coarse_samples: tuple[tuple[int, int], int] = ((3, 6), 3)
    init_forearm_m: float = 0.06
    lr_rotation: float = 0.03
    lr_translation_m: float = 0.004
    lr_joints: float = 0.04
    lr_scale: float = 0.01
    lr_finger: float = 0.01
    lr_decay: float = 0.3
    correspondence_every: int = 5
    samples_per_capsule: tuple[int, int] = (5, 6)
    samples_per_box_edge: int = 5
    robust_m: float = 0.004
    robust_start_m: float = 0.012
    coverage_truncate_m: float = 0.007
    coverage_clearance_m: float = 0.012
    crevice_m: float = 0.006
    coverage_forearm_m: float = 0.10
    silhouette_truncate_m: float = 0.02
    penetration_radius_m: float = 0.01
    object_lateral_m: float = 0.004
    object_neighbours: int = 4
    contact_m: float = 0.004
    object_tolerance_m: float = 0.002
    hand_length_range_m: tuple[float, float] = (0.14, 0.23)
    finger_factor_range: tuple[float, float] = (0.8, 1.25)
    natural_posture: dict[str, float] = Field(default_factory=lambda: dict(_NATURAL_POSTURE))
    w_data: float = 1.0
    w_coverage: float = 0.3
    w_silhouette: float = 0.3
    w_joint_limit: float = 1e-2
    w_posture: float = 2e-7
    w_abduction: float = 2e-5
    w_shape: float = 1.0
    w_finger_prior: float = 1e-5
    w_penetration: float = 10.0
    w_contact: float = 0.5
    strip_radius_m: float = Field(0.005, ge=0.0, le=0.05)
    strip_min_cos: float = Field(0.3, ge=-1.0, le=1.0)
    strip_spacing_m: float = Field(0.0015, gt=0.0002, le=0.02)
    completion_clearance_m: float | None = Field(0.002, ge=-0.02, le=0.02)

    @field_validator("finger_curls", "thumb_curls")
    @classmethod
    def _curl_lengths(cls, curls, info):
        most = 4 if info.field_name == "thumb_curls" else 3
        for curl in curls:
            if not 1 <= len(curl) <= most:
                raise ValueError(f"each alternative sets 1 to {most} joint angles (radians), got {list(curl)}")
        return curls


@dataclass(frozen=True)
class Silhouette:
    """One keyframe's masks and camera.

    Attributes:
        hand_mask: (H, W) bool, pixels of the hand (and forearm).
        object_mask: (H, W) bool, pixels of the object (it may hide the hand).
        intrinsics: the camera (pixels).
        T_camera_model: (4, 4) the model frame in this keyframe's camera (optical) frame.
    """

    hand_mask: np.ndarray
    object_mask: np.ndarray
    intrinsics: CameraIntrinsics
    T_camera_model: np.ndarray


@dataclass(frozen=True)
class HandObservation:
    """What the fit sees, in the model frame (camera frame of the first demonstration frame).

    Attributes:
        hand_points_m: (N, 3) fused hand surface points (may hold part of the forearm, and
            holes where the object hid the hand).
        hand_normals: (N, 3) their unit normals, outward (towards the cameras that saw them);
            the coverage term matches a model sample only to points facing its way.
        object_points_m: (M, 3) fused object surface points.
        object_normals: (M, 3) their outward unit normals.
        silhouettes: optional keyframes with masks and cameras.
    """

    hand_points_m: np.ndarray
    hand_normals: np.ndarray
    object_points_m: np.ndarray
    object_normals: np.ndarray
    silhouettes: tuple[Silhouette, ...] = ()


@dataclass
class InitDiagnostics:
    """One initialisation: where it started and how it ended.

    Attributes:
        label: its axis tilt and roll.
        coarse_loss: loss after the coarse stage (pose and scale only).
        middle_loss: loss after the middle stage (None when not carried on).
        fingers_recurled: fingers whose alternative curl beat this hypothesis's (only the
            best after the middle stage tries them); the fine stage then runs both.
        fine_loss: final loss of the fine stage (None when not carried on).
        terms: the fine stage's final value of every term (unweighted).
    """

    label: str
    coarse_loss: float
    middle_loss: float | None = None
    fingers_recurled: tuple[str, ...] = ()
    fine_loss: float | None = None
    terms: dict[str, float] = field(default_factory=dict)


@dataclass
class HandFit:
    """The fitted hand, in the model frame.

    Attributes:
        geometry: the fitted hand's dimensions (``ADULT_HAND.scaled(scale, finger_length)``).
        scale: overall scale of the adult template.
        finger_length: per-finger length factors.
        joint_angles: the 22 joints, radians (within their limits).
        T_model_hand: (4, 4) the hand (wrist) frame: x distal, y to the thumb, z dorsal.
        keypoints_model: (21, 3) KEYPOINT_NAMES order, metres.
        residual_m: RMS distance of the hand points to the fitted surface.
        mesh_vertices_m: (V, 3), mesh_faces: (F, 3) the fitted hand's tessellated solids.
        loss: the winner's final loss.
        initialisations: diagnostics per initialisation.
        seconds: wall time of the fit.
    """

    geometry: HandGeometry
    scale: float
    finger_length: dict[str, float]
    joint_angles: dict[str, float]
    T_model_hand: np.ndarray
    keypoints_model: np.ndarray
    residual_m: float
    mesh_vertices_m: np.ndarray
    mesh_faces: np.ndarray
    loss: float
    initialisations: list[InitDiagnostics]
    seconds: float

    @property
    def hand_length_m(self) -> float:
        return hand_length_m(self.geometry)


def on_hand_surface(points: np.ndarray, normals: np.ndarray, fit: HandFit, config: HandFitConfig) -> np.ndarray:
    """Which object points (model frame) lie on the fitted hand's surface, facing its way: a boolean mask.

    Hand pixels the segmenter called object are fused into the object volume where the hand
    was: on the hand's surface, with the hand's outward normal. The object's own surface
    next to a finger faces across it or against it (the finger touches it from outside), so
    the normals tell the two apart where distance alone cannot (a small can wrapped by the
    hand lies within millimetres of it nearly everywhere). The surface is sampled evenly
    (``strip_spacing_m``, seeded: the same fit gives the same mask).
    """
    if config.strip_radius_m <= 0 or len(points) == 0 or len(fit.mesh_faces) == 0:
        return np.zeros(len(points), dtype=bool)
    from scipy.spatial import cKDTree

    samples, sample_normals = hand_surface_samples(
        fit.mesh_vertices_m, fit.mesh_faces, config.strip_spacing_m, config.seed
    )
    distance, nearest = cKDTree(samples).query(points, distance_upper_bound=config.strip_radius_m)
    near = np.isfinite(distance)
    cos = np.zeros(len(points))
    cos[near] = np.einsum("ij,ij->i", normals[near], sample_normals[nearest[near]])
    return near & (cos > config.strip_min_cos)


def hand_surface_samples(vertices: np.ndarray, faces: np.ndarray, spacing_m: float, seed: int):
    """Points spread over a hand mesh's surface about ``spacing_m`` apart (1,000-200,000, seeded),
    with their faces' outward normals: ``(samples, normals)``, each (S, 3).
    """
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), process=False)
    count = int(np.clip(mesh.area / spacing_m**2, 1000, 200_000))
    samples, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return samples, mesh.face_normals[face]


def inside_hand(points: np.ndarray, fit: HandFit, clearance_m: float) -> np.ndarray:
    """Which ``points`` (model frame) lie inside the fitted hand or within ``clearance_m`` of it."""
    from demograsp.hand.mesh import hand_sdf

    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    return hand_sdf(fit.geometry, fit.joint_angles, points, fit.T_model_hand) < clearance_m


def _checked(name: str, array, columns: int = 3, min_rows: int = 0) -> np.ndarray:
    a = np.asarray(array, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != columns:
        raise InputError(f"hand fit: {name} must be an (N, {columns}) array, got shape {a.shape}")
    if len(a) < min_rows:
        raise InputError(f"hand fit: {name} has {len(a)} points, at least {min_rows} are needed")
    if not np.all(np.isfinite(a)):
        raise InputError(f"hand fit: {name} holds NaN or infinite values")
    return a


def _validate(observation: HandObservation, config: HandFitConfig):
    hand = _checked("hand_points_m", observation.hand_points_m, min_rows=config.min_hand_points)
    hand_n = _checked("hand_normals", observation.hand_normals)
    obj = _checked("object_points_m", observation.object_points_m, min_rows=config.min_object_points)
    obj_n = _checked("object_normals", observation.object_normals)
    if len(hand_n) != len(hand) or len(obj_n) != len(obj):
        raise InputError("hand fit: every hand and object point needs one normal (lengths differ)")
    for name, normals in (("hand_normals", hand_n), ("object_normals", obj_n)):
        if len(normals) and np.linalg.norm(normals, axis=1).min() < 1e-6:
            raise InputError(f"hand fit: {name} holds zero-length normals; give unit outward normals")
    for k, s in enumerate(observation.silhouettes):
        shape = (s.intrinsics.height, s.intrinsics.width)
        if np.shape(s.hand_mask) != shape or np.shape(s.object_mask) != shape:
            raise InputError(f"hand fit: silhouette {k}: masks must be {shape} like its intrinsics")
        if not is_rigid_transform(s.T_camera_model):
            raise InputError(f"hand fit: silhouette {k}: T_camera_model is not a rigid 4x4 transform")
        if not np.any(s.hand_mask):
            raise InputError(f"hand fit: silhouette {k}: the hand mask is empty")
    return hand, hand_n, obj, obj_n


def fit_hand(observation: HandObservation, config: HandFitConfig = HandFitConfig()) -> HandFit:
    """Fit the articulated hand (pose, joints, shape) to a fused hand observation.

    Args:
        observation: hand and object points (model frame) and optional silhouettes.
        config: the fit's tuning.

    Returns:
        The best hypothesis, with per-initialisation diagnostics.

    Raises:
        InputError: too few points, NaN/infinite values, mismatched shapes or bad silhouettes.
    """
    import torch

    started = time.perf_counter()
    hand, hand_n, obj, obj_n = _validate(observation, config)
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        problem = _Problem.build(hand, hand_n, obj, obj_n, observation.silhouettes, config)
        best, diagnostics = _optimise(problem, config)
    finally:
        torch.set_num_threads(previous_threads)
    return _result(best, diagnostics, started)


def _result(best: _Best, diagnostics: list[InitDiagnostics], started: float) -> HandFit:
    from demograsp.hand.mesh import hand_mesh

    geometry = ADULT_HAND.scaled(best.scale, best.finger_length)
    limits = joint_limits(geometry)
    q = {name: float(np.clip(v, *limits[name])) for name, v in best.joint_angles.items()}
    keypoints = forward_kinematics(geometry, q, best.T_model_hand)
    vertices, faces = hand_mesh(geometry, q, best.T_model_hand)
    return HandFit(
        geometry=geometry,
        scale=best.scale,
        finger_length=best.finger_length,
        joint_angles=q,
        T_model_hand=best.T_model_hand,
        keypoints_model=keypoints,
        residual_m=best.residual_m,
        mesh_vertices_m=vertices,
        mesh_faces=faces,
        loss=best.loss,
        initialisations=diagnostics,
        seconds=round(time.perf_counter() - started, 3),
    )


@dataclass
class _Best:
    scale: float
    finger_length: dict[str, float]
    joint_angles: dict[str, float]
    T_model_hand: np.ndarray
    residual_m: float
    loss: float


@dataclass
class _Problem:
    """The observation as tensors and search trees, plus the differentiable hand."""

    model: object  # TorchHand
    hand: object  # (N, 3) tensor
    hand_normals: object  # (N, 3) tensor, unit
    hand_tree: object
    coarse_index: np.ndarray
    obj: object  # (M, 3) tensor
    obj_normals: object
    obj_tree: object
    obj_normals_np: np.ndarray
    hand_np: np.ndarray
    obj_np: np.ndarray
    silhouettes: list[tuple]  # (distance transform (1, 1, H, W) px, fx, fy, cx, cy, R, t)
    posture: object  # (22,) tensor
    abduction: object  # indices of the four long fingers' abduction joints
    length_base_m: float  # hand length = scale * (length_base_m + middle factor * length_fingers_m)
    length_fingers_m: float

    @classmethod
    def build(cls, hand, hand_n, obj, obj_n, silhouettes, config: HandFitConfig) -> _Problem:
        import torch
        from scipy.ndimage import distance_transform_edt
        from scipy.spatial import cKDTree

        from demograsp.hand.torch_model import TorchHand

        keep = _stable_subset(hand, config.max_hand_points, config.seed)
        hand, hand_n = hand[keep], hand_n[keep]
        hand_n = hand_n / np.maximum(np.linalg.norm(hand_n, axis=1, keepdims=True), 1e-12)
        coarse = _stable_subset(hand, config.coarse_points, config.seed + 1)
        obj_n = obj_n / np.maximum(np.linalg.norm(obj_n, axis=1, keepdims=True), 1e-12)
        model = TorchHand(ADULT_HAND, torch.float32)
        sils = []
        for s in silhouettes:
            dt = distance_transform_edt(~(np.asarray(s.hand_mask, bool) | np.asarray(s.object_mask, bool)))
            T = np.asarray(s.T_camera_model, dtype=np.float64)
            k = s.intrinsics
            sils.append(
                (
                    torch.as_tensor(dt, dtype=torch.float32)[None, None],
                    k.fx,
                    k.fy,
                    k.cx,
                    k.cy,
                    torch.as_tensor(T[:3, :3], dtype=torch.float32),
                    torch.as_tensor(T[:3, 3], dtype=torch.float32),
                )
            )
        unknown = sorted(set(config.natural_posture) - set(model.joint_names))
        if unknown:
            raise InputError(f"hand fit: natural_posture names unknown joints {unknown}")
        middle = ADULT_HAND.finger("middle")
        return cls(
            model=model,
            hand=torch.as_tensor(hand, dtype=torch.float32),
            hand_normals=torch.as_tensor(hand_n, dtype=torch.float32),
            hand_tree=cKDTree(hand),
            coarse_index=coarse,
            obj=torch.as_tensor(obj, dtype=torch.float32),
            obj_normals=torch.as_tensor(obj_n, dtype=torch.float32),
            obj_tree=cKDTree(obj),
            obj_normals_np=obj_n,
            hand_np=hand,
            obj_np=obj,
            silhouettes=sils,
            posture=model.q_tensor(config.natural_posture)[0],
            abduction=[model.joint_names.index(f"{f}_mcp_abd") for f in FINGER_NAMES[1:]],
            length_base_m=float(middle.base_xyz_m[0]),
            length_fingers_m=float(sum(middle.lengths_m)),
        )


def _stable_subset(points: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Sorted indices of up to ``count`` points, picked by a hash of each point's millimetre cell.

    A random draw by index changes entirely when one point is added or lost upstream (a
    re-run of the fusion often differs by a few); this one keeps nearly every point it kept
    before, so the fit sees nearly the same data and teaching the same folder twice gives
    nearly the same hand.
    """
    if len(points) <= count:
        return np.arange(len(points))
    cells = np.floor(np.asarray(points, dtype=np.float64) / 1e-3).astype(np.int64).view(np.uint64)
    with np.errstate(over="ignore"):
        h = np.full(len(points), np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(1))
        for k in range(3):  # splitmix64-style mixing of the three cell coordinates
            h = (h ^ cells[:, k]) * np.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> np.uint64(31)
            h *= np.uint64(0x94D049BB133111EB)
            h ^= h >> np.uint64(29)
    return np.sort(np.argsort(h, kind="stable")[:count])


def _frame(x_axis: np.ndarray, roll: float) -> np.ndarray:
    """A rotation whose x axis is ``x_axis``, turned by ``roll`` about it."""
    x = x_axis / np.linalg.norm(x_axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    c, s = math.cos(roll), math.sin(roll)
    return np.stack([x, c * y + s * z, -s * y + c * z], axis=1)


def _initial_rotations(problem: _Problem, config: HandFitConfig) -> tuple[np.ndarray, list[str]]:
    """Candidate R_model_hand: distal axis from the forearm side of the hand points to the object side."""
    hand = problem.hand_np
    d_obj = problem.obj_tree.query(hand)[0]
    far = hand[d_obj > config.far_from_object_m]
    if len(far) < 20:  # little forearm left: the quarter of the points farthest from the object
        far = hand[np.argsort(d_obj)[-max(20, len(hand) // 4) :]]
    near = hand[d_obj <= np.quantile(d_obj, 0.3)]
    axis = near.mean(axis=0) - far.mean(axis=0)
    if np.linalg.norm(axis) < 1e-6:
        axis = problem.obj_np.mean(axis=0) - hand.mean(axis=0)
    axis /= np.linalg.norm(axis)
    rotations, labels = [], []
    for tilt in config.init_tilts_rad:
        directions = (
            [0.0] if tilt == 0.0 else np.arange(config.init_tilt_directions) * 2 * math.pi / config.init_tilt_directions
        )
        for phi in directions:
            base = _frame(axis, phi)
            tilted = base @ np.array([math.cos(tilt), math.sin(tilt), 0.0])
            for k in range(config.init_rolls):
                roll = 2 * math.pi * k / config.init_rolls
                rotations.append(_frame(tilted, roll))
                labels.append(
                    f"tilt {math.degrees(tilt):.0f} deg dir {math.degrees(phi):.0f}, roll {math.degrees(roll):.0f}"
                )
    return np.stack(rotations), labels


class _Hypotheses:
    """B hypotheses' parameters: R = exp(omega) R0, t, q, log scale, finger factors."""

    def __init__(self, R0, t, q, log_scale, finger):
        import torch

        self.R0 = R0
        self.omega = torch.zeros(len(R0), 3, requires_grad=True)
        self.t = t.clone().requires_grad_(True)
        self.q = q.clone().requires_grad_(True)
        self.log_scale = log_scale.clone().requires_grad_(True)
        self.finger = finger.clone().requires_grad_(True)

    def rotation(self):
        from demograsp.hand.torch_model import rodrigues

        return rodrigues(self.omega) @ self.R0

    def state(self, model):
        return model.forward(self.rotation(), self.t, self.q, self.log_scale.exp(), self.finger)

    def select(self, index):
        import torch

        with torch.no_grad():
            R0 = self.rotation()[index]
            return _Hypotheses(R0, self.t[index], self.q[index], self.log_scale[index], self.finger[index])


@dataclass(frozen=True)
class _Stage:
    """One optimisation stage: which terms, which parameters, how long."""

    iterations: int
    terms: tuple[str, ...]
    learn_joints: bool  # joints and finger factors too (else pose and scale only)
    samples: tuple  # (per_capsule, per_box_edge) of the surface samples
    decay: float  # step sizes fall geometrically to this fraction
    refresh_self: bool  # recompute which samples are exposed at every refresh (joints move)
    robust_m: tuple[float, float]  # Cauchy scale of the data term, first and last step (geometric between)


def _self_masks(state, samples, config: HandFitConfig):
    """(exposed, open): samples on the union's surface, and those not facing into a crevice."""
    import torch

    with torch.no_grad():
        p = samples.points
        exposed = state.solids.sdf(p) > -1e-3
        # a step out along the normal that lands in another solid: between fingers, hidden
        open_side = state.solids.sdf(p + config.crevice_m * samples.normals) > 0.0
    return exposed, open_side


class _Correspondences:
    """Nearest neighbours and masks for the current hypotheses, refreshed every few steps (no gradient)."""

    def __init__(self, problem: _Problem, state, samples, points, config: HandFitConfig, stage: _Stage, masks):
        import torch

        B, S, _ = samples.points.shape
        flat = samples.points.detach().reshape(-1, 3).numpy()
        with torch.no_grad():
            self.point_capsules = state.solids.nearest_capsules(points[None].expand(B, -1, -1), 2)
        exposed, open_side = masks
        self.exposed = exposed.float()
        k = config.object_neighbours if "penetration" in stage.terms else 1
        d_obj, obj_index = problem.obj_tree.query(flat, k=k, workers=config.threads)
        d_obj, obj_index = d_obj.reshape(len(flat), -1), obj_index.reshape(len(flat), -1)
        if "coverage" in stage.terms:
            hand_index = problem.hand_tree.query(flat, workers=config.threads)[1]
            self.hand_index = torch.as_tensor(hand_index.reshape(B, S))
            d = torch.as_tensor(d_obj[:, 0].reshape(B, S), dtype=torch.float32)
            forearm = torch.as_tensor(samples.part == "forearm")[None]
            visible = exposed & open_side & (d > config.coverage_clearance_m)
            self.coverage = (visible & ~(forearm & (d > config.coverage_forearm_m))).float()
        if "penetration" in stage.terms:
            o, n = problem.obj_np[obj_index[:, 0]], problem.obj_normals_np[obj_index[:, 0]]
            trusted = _trusted(flat, o, n, config.penetration_radius_m, config.object_lateral_m)
            self.near_object = (exposed & torch.as_tensor(trusted.reshape(B, S))).float()
            self.obj_index = torch.as_tensor(obj_index.reshape(B, S, -1))
        if "contact" in stage.terms:
            tips = _tips(state).detach()
            radii = _tip_radii(state).detach()
            reach = config.contact_m + radii.reshape(-1).numpy()
            index, trusted = _object_neighbours(problem, tips.reshape(-1, 3).numpy(), reach, config)
            self.tip_index = index.reshape(B, 5, -1)
            centre = _object_sdf(problem, tips, self.tip_index)
            gap = centre - radii
            # a tip whose centre is behind the object's planes is not touching it: the points are
            # the tip's own surface the segmenter called object (or the tip is deep inside, which
            # the penetration term handles)
            in_front = centre > 0.0
            self.tip_contact = (torch.as_tensor(trusted.reshape(B, 5)) & in_front & (gap < config.contact_m)).float()


def _object_neighbours(problem: _Problem, points: np.ndarray, radius_m: float, config: HandFitConfig):
    """The k nearest object points of each point (tensor of indices) and where their planes are trusted."""
    import torch

    k = config.object_neighbours
    d, index = problem.obj_tree.query(points, k=k, workers=config.threads)
    index = index.reshape(len(points), k)
    o, n = problem.obj_np[index[:, 0]], problem.obj_normals_np[index[:, 0]]
    trusted = _trusted(points, o, n, radius_m, config.object_lateral_m)
    return torch.as_tensor(index), trusted


def _object_sdf(problem: _Problem, points, index):
    """Signed distance (m) of points (..., 3) to the object from its k nearest points' planes (..., k).

    The largest of the plane distances: a point counts as inside only when it is behind
    every neighbouring plane, so convex edges and corners do not read as penetration.
    """
    o, n = problem.obj[index], problem.obj_normals[index]
    return ((points[..., None, :] - o) * n).sum(-1).max(dim=-1).values


def _trusted(points, o, n, radius_m, lateral_m) -> np.ndarray:
    """Where the plane of the nearest object point predicts the object's signed distance.

    Trusted: the point is within ``radius_m`` of that object point and lies in a cone of
    half-angle atan(1/2) (27 degrees) about its normal (or within ``lateral_m`` of the normal line). Off the cone the
    nearest point is the rim of a hole (the surface hidden under the fingers) or an edge.
    """
    offset = points - o
    sd = (offset * n).sum(-1)
    lateral = np.linalg.norm(offset - sd[:, None] * n, axis=1)
    return (np.linalg.norm(offset, axis=1) < radius_m) & (lateral <= np.maximum(lateral_m, 0.5 * np.abs(sd)))


def _tips(state):
    """(B, 5, 3) fingertip cap centres (the distal capsules' far ends)."""
    return state.solids.capsule_b[:, 4::3]


def _tip_radii(state):
    return state.solids.capsule_radius[:, 4::3]


def _silhouette(problem: _Problem, p, exposed, config: HandFitConfig):
    """(B,) mean squared metric distance of projected samples to the hand-or-object masks."""
    import torch
    import torch.nn.functional as F

    total = torch.zeros(p.shape[0])
    for dt, fx, fy, cx, cy, R, t in problem.silhouettes:
        pc = (p[..., None, :] * R).sum(-1) + t  # R @ p (a broadcast beats mm on skinny shapes)
        z = pc[..., 2].clamp(min=0.05)
        u = fx * pc[..., 0] / z + cx
        v = fy * pc[..., 1] / z + cy
        H, W = dt.shape[-2:]
        inside = ((u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1) & (pc[..., 2] > 0.05)).float() * exposed
        grid = torch.stack([u / (W - 1) * 2 - 1, v / (H - 1) * 2 - 1], dim=-1).reshape(1, -1, 1, 2)
        px = F.grid_sample(dt, grid, align_corners=True, padding_mode="border").reshape(p.shape[:2])
        metric = (px * z / fx).clamp(max=config.silhouette_truncate_m)  # pixels -> metres at the sample
        total = total + (inside * metric**2).sum(-1) / inside.sum(-1).clamp(min=1.0)
    return total / max(len(problem.silhouettes), 1)


def _terms(
    problem: _Problem, hyp: _Hypotheses, state, samples, points, corr, config: HandFitConfig, use, robust_m: float
) -> dict:
    """Every term of ``use`` per hypothesis, (B,) tensors (unweighted)."""
    import torch

    model = problem.model
    B = hyp.t.shape[0]
    out = {}
    p = samples.points
    # data: hand points to the model surface (Cauchy-robust)
    sdf = state.solids.sdf_near(points[None].expand(B, -1, -1), corr.point_capsules)
    sigma2 = robust_m**2
    out["data"] = (sigma2 * torch.log1p(sdf**2 / sigma2)).mean(-1)
    if "coverage" in use:  # visible model samples to the nearest observed hand point (truncated)
        d = (p - problem.hand[corr.hand_index]).norm(dim=-1).clamp(max=config.coverage_truncate_m)
        # a point whose normal opposes the sample's is the other side of a thin part: no match
        agree = (samples.normals * problem.hand_normals[corr.hand_index]).sum(-1).detach() > 0.0
        d = torch.where(agree, d, torch.full_like(d, config.coverage_truncate_m))
        out["coverage"] = (corr.coverage * d**2).sum(-1) / corr.coverage.sum(-1).clamp(min=1.0)
    if "silhouette" in use:
        out["silhouette"] = _silhouette(problem, p, corr.exposed, config)
    if "penetration" in use:  # samples inside the object (nearest object point's plane)
        depth = torch.relu(-_object_sdf(problem, p, corr.obj_index) - config.object_tolerance_m)
        out["penetration"] = (corr.near_object * depth**2).mean(-1)
    if "contact" in use:  # fingertips ending near the object pulled onto its surface
        tips = _tips(state)
        gap = _object_sdf(problem, tips, corr.tip_index) - _tip_radii(state)
        out["contact"] = (corr.tip_contact * torch.relu(gap.abs() - config.object_tolerance_m) ** 2).mean(-1)
    # priors: joint limits (barrier), natural posture and finger spread (weak), shape
    dq = hyp.q - problem.posture
    out["joint_limit"] = (torch.relu(model.lower - hyp.q) ** 2 + torch.relu(hyp.q - model.upper) ** 2).sum(-1)
    out["posture"] = (dq**2).sum(-1)
    out["abduction"] = (dq[:, problem.abduction] ** 2).sum(-1)
    length = hyp.log_scale.exp() * (problem.length_base_m + hyp.finger[:, 2] * problem.length_fingers_m)
    (l_lo, l_hi), (f_lo, f_hi) = config.hand_length_range_m, config.finger_factor_range
    barrier = torch.relu(l_lo - length) ** 2 + torch.relu(length - l_hi) ** 2
    finger_barrier = (torch.relu(f_lo - hyp.finger) ** 2 + torch.relu(hyp.finger - f_hi) ** 2).sum(-1)
    out["shape"] = barrier + 0.01 * finger_barrier  # 0.01: a factor off by 0.1 weighs like 1 cm of length
    out["finger_prior"] = ((hyp.finger - 1.0) ** 2).sum(-1)
    return {name: out[name] for name in use}


_TERMS = (
    "data",
    "coverage",
    "silhouette",
    "penetration",
    "contact",
    "joint_limit",
    "posture",
    "abduction",
    "shape",
    "finger_prior",
)


def _total(out: dict, config: HandFitConfig):
    return sum(getattr(config, f"w_{name}") * value for name, value in out.items())


class _Adam:
    """Adam (Kingma & Ba) on a few parameter groups ``{"params": [...], "lr": ...}``.

    Written out because ``torch.optim`` imports torch._dynamo on first use (about a second).
    """

    def __init__(self, groups, betas=(0.9, 0.999), eps=1e-8):
        import torch

        self.param_groups = groups
        self.betas, self.eps, self.steps = betas, eps, 0
        self._m = [[torch.zeros_like(p) for p in g["params"]] for g in groups]
        self._v = [[torch.zeros_like(p) for p in g["params"]] for g in groups]

    def zero_grad(self):
        for g in self.param_groups:
            for p in g["params"]:
                p.grad = None

    def step(self):
        import torch

        self.steps += 1
        b1, b2 = self.betas
        c1, c2 = 1.0 - b1**self.steps, 1.0 - b2**self.steps
        with torch.no_grad():
            for g, ms, vs in zip(self.param_groups, self._m, self._v):
                for p, m, v in zip(g["params"], ms, vs):
                    if p.grad is None:
                        continue
                    m.mul_(b1).add_(p.grad, alpha=1.0 - b1)
                    v.mul_(b2).addcmul_(p.grad, p.grad, value=1.0 - b2)
                    p.sub_(g["lr"] * (m / c1) / ((v / c2).sqrt() + self.eps))


def _run_stage(problem: _Problem, hyp: _Hypotheses, points, stage: _Stage, config: HandFitConfig):
    """Adam on the stage's terms; returns the final (B,) loss and terms."""
    import torch

    groups = [
        {"params": [hyp.omega], "lr": config.lr_rotation},
        {"params": [hyp.t], "lr": config.lr_translation_m},
        {"params": [hyp.log_scale], "lr": config.lr_scale},
    ]
    if stage.learn_joints:
        groups += [{"params": [hyp.q], "lr": config.lr_joints}, {"params": [hyp.finger], "lr": config.lr_finger}]
    optimiser = _Adam(groups)
    base_lr = [g["lr"] for g in groups]
    use = tuple(t for t in _TERMS if t in stage.terms and (t != "silhouette" or problem.silhouettes))
    masks = corr = None

    def refresh():
        nonlocal masks
        with torch.no_grad():
            state = hyp.state(problem.model)
            samples = state.solids.surface_samples(*stage.samples)
            if masks is None or stage.refresh_self:
                masks = _self_masks(state, samples, config)
            return _Correspondences(problem, state, samples, points, config, stage, masks)

    for step in range(stage.iterations):
        if step % config.correspondence_every == 0:
            corr = refresh()
        for g, lr in zip(optimiser.param_groups, base_lr):
            g["lr"] = lr * stage.decay ** (step / max(stage.iterations - 1, 1))
        optimiser.zero_grad()
        state = hyp.state(problem.model)
        samples = state.solids.surface_samples(*stage.samples)
        robust = stage.robust_m[0] * (stage.robust_m[1] / stage.robust_m[0]) ** (step / max(stage.iterations - 1, 1))
        _total(_terms(problem, hyp, state, samples, points, corr, config, use, robust), config).sum().backward()
        optimiser.step()
    corr = refresh()
    with torch.no_grad():
        state = hyp.state(problem.model)
        samples = state.solids.surface_samples(*stage.samples)
        out = _terms(problem, hyp, state, samples, points, corr, config, use, stage.robust_m[1])
        return _total(out, config), out


def _initial_hypotheses(problem: _Problem, config: HandFitConfig) -> tuple[_Hypotheses, list[str]]:
    """Rotations from :func:`_initial_rotations`, translated so the model's near part sits on the points."""
    import torch

    rotations, labels = _initial_rotations(problem, config)
    B = len(rotations)
    R0 = torch.as_tensor(rotations, dtype=torch.float32)
    q = problem.posture.expand(B, -1).clone()
    with torch.no_grad():
        state = problem.model.forward(R0, torch.zeros(B, 3), q, torch.ones(B), torch.ones(B, 5))
        samples = state.solids.surface_samples(*config.coarse_samples)
        # the part of the model the cut keeps: the hand and the forearm near the wrist
        local_x = (samples.points @ R0)[..., 0]  # x in the hand frame (the wrist is at 0)
        keep = torch.as_tensor(samples.part != "forearm")[None] | (local_x > -config.init_forearm_m)
        centre = (samples.points * keep[..., None]).sum(1) / keep.sum(1, keepdim=True)
    target = torch.as_tensor(problem.hand_np.mean(axis=0), dtype=torch.float32)
    return _Hypotheses(R0, target[None] - centre, q, torch.zeros(B), torch.ones(B, 5)), labels


def _concat(a: _Hypotheses, b: _Hypotheses) -> _Hypotheses:
    import torch

    with torch.no_grad():
        return _Hypotheses(
            torch.cat([a.rotation(), b.rotation()]),
            torch.cat([a.t, b.t]),
            torch.cat([a.q, b.q]),
            torch.cat([a.log_scale, b.log_scale]),
            torch.cat([a.finger, b.finger]),
        )


def _finger_variants(problem: _Problem, base: _Hypotheses, points, config: HandFitConfig):
    """Re-curl fingers stuck in a wrong basin: each finger's alternatives, optimised briefly.

    One batch: the base hypothesis and, per finger, the base with that finger's joints set
    to each alternative (``config.finger_curls``, ``config.thumb_curls``) and its length
    factor reset to 1. A finger takes the alternative whose loss beats the base's.

    Returns:
        (the fingers changed, the base with them changed: one hypothesis).
    """
    import torch

    names = problem.model.joint_names
    with torch.no_grad():
        q0, f0 = base.q[0].clone(), base.finger[0].clone()
        rows, fingers, which = [q0], [f0], [None]
        for k, finger in enumerate(FINGER_NAMES):
            joints = [names.index(j) for j in ADULT_HAND.finger(finger).joint_names]
            curls = config.thumb_curls if finger == "thumb" else config.finger_curls
            for curl in curls:
                q, f = q0.clone(), f0.clone()
                q[joints[-len(curl) :]] = torch.tensor(curl, dtype=q.dtype)
                f[k] = 1.0
                rows.append(q)
                fingers.append(f)
                which.append(k)
        B = len(rows)
        hyp = _Hypotheses(
            base.rotation().expand(B, -1, -1).clone(),
            base.t.expand(B, -1),
            torch.stack(rows),
            base.log_scale.expand(B),
            torch.stack(fingers),
        )
    # judged with the fine stage's sharp kernel: the wide one hardly tells the curls apart
    robust = (config.robust_start_m, config.robust_m)
    stage = _Stage(config.variant_iterations, _TERMS, True, config.coarse_samples, 1.0, True, robust)
    loss, _ = _run_stage(problem, hyp, points, stage, config)
    changed = []
    with torch.no_grad():
        q, f = hyp.q[0].clone(), hyp.finger[0].clone()
        for k, finger in enumerate(FINGER_NAMES):
            rows_k = [i for i, w in enumerate(which) if w == k]
            j = min(rows_k, key=lambda i: float(loss[i]))
            if float(loss[j]) < float(loss[0]):
                joints = [names.index(n) for n in ADULT_HAND.finger(finger).joint_names]
                q[joints], f[k] = hyp.q[j, joints], hyp.finger[j, k]
                changed.append(finger)
        out = _Hypotheses(hyp.rotation()[:1], hyp.t[:1], q[None], hyp.log_scale[:1], f[None])
    return tuple(changed), out


def _final_recurl(
    problem: _Problem, hyp: _Hypotheses, loss, w: int, diagnostics: InitDiagnostics, config: HandFitConfig
):
    """Re-curl the fine stage's winner: a finger can end in the wrong basin after the fine stage too.

    The middle stage's re-curling (:func:`_finger_variants`) tries the alternatives on the
    middle stage's best only, on the coarse points; the winner of the fine stage is often
    another hypothesis, or the same one after its fingers settled. Here its alternatives are
    tried once more on all the hand points; when some finger's beats it, the winner and the
    re-curled copy both run ``final_recurl_iterations`` more steps at the sharp kernel and the
    fine stage's last step sizes, and the lowest loss of the three (the winner as it was, after
    those steps, the copy after them) wins.

    Returns:
        (hypotheses, their losses, the winner's index): unchanged when no finger changed.
    """
    import torch

    winner = hyp.select(torch.tensor([w]))
    recurled, copy = _finger_variants(problem, winner, problem.hand, config)
    if not recurled:
        return hyp, loss, w
    both = _concat(winner, copy)
    samples = (tuple(config.samples_per_capsule), config.samples_per_box_edge)
    sharp = (config.robust_m, config.robust_m)
    polish = _Stage(config.final_recurl_iterations, _TERMS, True, samples, 1.0, True, sharp)
    saved = (config.lr_rotation, config.lr_translation_m, config.lr_joints, config.lr_scale, config.lr_finger)
    last = config.model_copy(update={k: v * config.lr_decay for k, v in zip(_LR_FIELDS, saved)})
    both_loss, out = _run_stage(problem, both, problem.hand, polish, last)
    k = int(float(both_loss[1]) < float(both_loss[0]))
    if float(both_loss[k]) >= float(loss[w]):  # the steps did not help: the fine stage's winner stays
        return hyp, loss, w
    if k:
        diagnostics.fingers_recurled = tuple(dict.fromkeys((*diagnostics.fingers_recurled, *recurled)))
    diagnostics.fine_loss = float(both_loss[k])
    diagnostics.terms = {name: float(value[k]) for name, value in out.items()}
    return both, both_loss, k


_LR_FIELDS = ("lr_rotation", "lr_translation_m", "lr_joints", "lr_scale", "lr_finger")


def _distinct(hyp: _Hypotheses, loss, count: int, min_angle_rad: float):
    """Indices of up to ``count`` hypotheses, best loss first, each turned at least
    ``min_angle_rad`` from those before (several restarts that reached one pose count once).
    Filled up with the best of the rest when fewer are distinct.
    """
    import torch

    with torch.no_grad():
        R = hyp.rotation()
    order = torch.argsort(loss).tolist()
    chosen: list[int] = []
    for i in order:
        if len(chosen) == count:
            break
        cos = [(torch.trace(R[i].T @ R[j]) - 1.0) / 2.0 for j in chosen]
        if all(float(c) < math.cos(min_angle_rad) for c in cos):
            chosen.append(i)
    chosen += [i for i in order if i not in chosen][: count - len(chosen)]
    return torch.as_tensor(chosen)


def _optimise(problem: _Problem, config: HandFitConfig) -> tuple[_Best, list[InitDiagnostics]]:
    import torch

    hyp, labels = _initial_hypotheses(problem, config)
    wide = (config.robust_start_m, config.robust_start_m)
    coarse_terms = ("data", "coverage", "silhouette", "shape")
    coarse = _Stage(config.coarse_iterations, coarse_terms, False, config.coarse_samples, 1.0, False, wide)
    coarse_points = problem.hand[torch.as_tensor(problem.coarse_index)]
    coarse_loss, _ = _run_stage(problem, hyp, coarse_points, coarse, config)
    diagnostics = [InitDiagnostics(label, float(v)) for label, v in zip(labels, coarse_loss)]
    # middle stage: the best few, joints free, every term, still on the coarse data
    order = _distinct(hyp, coarse_loss, config.middle_keep, config.distinct_rad)
    middle_hyp = hyp.select(order)
    middle = _Stage(config.middle_iterations, _TERMS, True, config.coarse_samples, 1.0, True, wide)
    middle_loss, _ = _run_stage(problem, middle_hyp, coarse_points, middle, config)
    for k, index in enumerate(order.tolist()):
        diagnostics[index].middle_loss = float(middle_loss[k])
    # fingers caught in the wrong basin (curled vs straight): try each one's alternatives on the best
    chosen = _distinct(middle_hyp, middle_loss, config.keep, config.distinct_rad)
    best = int(chosen[0])
    recurled, fingers_hyp = _finger_variants(problem, middle_hyp.select(torch.tensor([best])), coarse_points, config)
    diagnostics[int(order[best])].fingers_recurled = recurled
    # fine stage: the best of those (and the best with its fingers re-curled) on all the data
    fine_hyp = _concat(fingers_hyp, middle_hyp.select(chosen)) if recurled else middle_hyp.select(chosen)
    order = torch.cat([order[chosen[:1]], order[chosen]]) if recurled else order[chosen]
    samples = (tuple(config.samples_per_capsule), config.samples_per_box_edge)
    robust = (config.robust_start_m, config.robust_m)
    fine = _Stage(config.fine_iterations, _TERMS, True, samples, config.lr_decay, True, robust)
    fine_loss, out = _run_stage(problem, fine_hyp, problem.hand, fine, config)
    for k, index in reversed(list(enumerate(order.tolist()))):  # a re-curled copy reports over its original
        if diagnostics[index].fine_loss is None or float(fine_loss[k]) < diagnostics[index].fine_loss:
            diagnostics[index].fine_loss = float(fine_loss[k])
            diagnostics[index].terms = {name: float(value[k]) for name, value in out.items()}
    w = int(torch.argmin(fine_loss))
    if config.final_recurl_iterations:
        fine_hyp, fine_loss, w = _final_recurl(problem, fine_hyp, fine_loss, w, diagnostics[int(order[w])], config)
    with torch.no_grad():
        T = np.eye(4)
        T[:3, :3] = fine_hyp.rotation()[w].double().numpy()
        T[:3, 3] = fine_hyp.t[w].double().numpy()
        sdf = fine_hyp.state(problem.model).solids.sdf(problem.hand[None].expand(len(fine_loss), -1, -1))[w]
        U, _, Vt = np.linalg.svd(T[:3, :3])  # re-orthonormalise (float32 rotations drift slightly)
        T[:3, :3] = U @ Vt
        best = _Best(
            scale=float(fine_hyp.log_scale[w].exp()),
            finger_length={name: float(v) for name, v in zip(FINGER_NAMES, fine_hyp.finger[w].tolist())},
            joint_angles=dict(zip(problem.model.joint_names, fine_hyp.q[w].tolist())),
            T_model_hand=T,
            residual_m=float(torch.sqrt((sdf**2).mean())),
            loss=float(fine_loss[w]),
        )
    return best, diagnostics
