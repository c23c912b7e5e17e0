"""Grasp choice: every stored grasp of a found object, carried into the scene and ranked by what the robot can do.

A detection brings one or more poses that explain the data about equally (symmetric
objects: the two ends of a bottle, the turns of a can). Each pose carries each of the
record's grasps, and each grasp also turned half about the approach axis (the HSR's two
fingers are alike). Each grasp is also offered tilted about its closing axis through the
pinch point (``tilts_deg``, up to 120 degrees either way): the fingers meet the object
where the person's did while the approach levels out (a person's forearm often comes from
below, where the robot's arm would go through the table) or comes from above; each degree
of tilt costs utility. Every candidate is slid along its closing axis so the fingers sit
evenly about the stored shape's section between them (a person's pinch is rarely centred),
its opening widened when that section needs it; before that it is squared up: turned up to
``square_deg`` about the axis across its fingers to where that section is narrowest (a hand
fitted from a partial demonstration is often 20 degrees off, and a slanted pinch slips).
A candidate whose fingertips stop short of the place where that section is widest (a
can's axis) is slid forward along its approach until they pass it by ``engage_m``, when
the slid one is clear: fingers closing on a can's near side squeeze it out of the hand.
Then it is slid along the axis across its fingers towards the stored shape's centroid (up
to ``toward_centre_max_m``, or half of that), when the section there fits the gripper
and the slid one is clear: a person pinches a can by its rim, where the HSR's narrow pads
let it turn out of the hand.
A candidate is kept when

- its approach climbs no more than ``max_approach_up_deg`` above the horizontal;
- its opening is within the gripper's range (:data:`demograsp.hsr.gripper.MAX_OPENING_M`);
- the palm and both fingers (the robot's own link boxes at the opening, the ones the
  simulator collides), at the grasp and at the pre-grasp, stay above the support plane
  (the pads may touch it: flat objects) and clear of every other cluster, and do not cut
  into the object itself;
- the stored surface between its fingers is not surface the camera saw through (given the
  frame: :class:`SceneView`): a record can hold surface the object does not have, most
  often the demonstrator's hand the segmenter called object, and it lies where the person
  held the object, where the taught grasp closes;

then ranked by the pose's score less a posture penalty (how far the wrist must wind from
the HSR's usual reaching postures, :func:`demograsp.hsr.ik.posture_distance`), and the best
are checked with the robot's whole-body IK (:func:`demograsp.hsr.ik.whole_body_ik`, in closed
form: ``[grasper.choose.ik] method``; the
table's footprint keeps the base out, and a collision callback of our own keeps points on
the arm's shapes, the robot's own :mod:`demograsp.hsr.geometry`, clear of the table and of
the other clusters). Reachable candidates come first, not yet
checked ones after them; unreachable ones are dropped. IK verdicts are cached by the
quantised palm pose, so a static scene seen frame after frame is solved once.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from demograsp.hsr.geometry import surface_points
from demograsp.hsr.gripper import (
    MAX_OPENING_M,
    PAD_LINKS,
    PAD_WIDTH_M,
    fingertip_depth,
    fingertip_depths,
    gripper_link_boxes,
)
from demograsp.hsr.ik import ARM_SEEDS, base_penetration, palm_pose_jacobian, whole_body_ik
from demograsp.hsr.kinematics import JOINTS_BY_NAME, forward_kinematics_many
from grasper.config import ChooseConfig
from grasper.transforms import rotate, to_frame, transform

__all__ = ["Candidate", "IKCache", "GraspChooser", "SceneView", "posture_distance"]

_HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0, 1.0])
# The arm's links from the shoulder to the wrist (the hand itself is checked as boxes at the grasp).
_ARM_LINKS = ("arm_flex_link", "arm_roll_link", "wrist_flex_link", "wrist_ft_sensor_mount_link", "wrist_roll_link")


@dataclass(frozen=True)
class Candidate:
    """One grasp of one pose: hand_palm_link in the base frame, opening, where it came from, and its ranking."""

    pose_index: int
    source: str
    T_base_object: np.ndarray
    T_base_palm: np.ndarray
    opening_m: float
    score: float
    utility: float
    reachable: bool | None  # None: not checked with IK


@dataclass(frozen=True)
class SceneView:
    """What the camera saw: the frame's depth (metres, 0 = no reading), its camera and ``T_camera_base``."""

    depth_m: np.ndarray
    intrinsics: object
    T_camera_base: np.ndarray


def _seed_rotations() -> np.ndarray:
    """hand_palm_link orientations of the IK's seed postures, base facing +x (the robot's own model)."""
    out = []
    for seed in ARM_SEEDS:
        x = np.array([0.0, 0.0, 0.0, 0.3, *seed])
        x[7] = 0.0
        out.append(palm_pose_jacobian(x)[0][:3, :3])
    return np.asarray(out)


_SEEDS = _seed_rotations()


def posture_distance(T_base_palm: np.ndarray) -> float:
    """How far (rad) a palm orientation is from the nearest seed posture with the base facing it.

    The same measure as :func:`demograsp.hsr.ik.posture_distance` (base at the origin): turning
    the base about z turns every seed's palm with it, so the eight forward-kinematics runs are
    done once at import instead of for every candidate.
    """
    return float(_posture_distances(np.asarray(T_base_palm, dtype=np.float64)[None])[0])


def _posture_distances(Ts: np.ndarray) -> np.ndarray:
    """:func:`posture_distance` of (K, 4, 4) palm poses: (K,) radians."""
    facing = np.arctan2(Ts[:, 1, 3], Ts[:, 0, 3])
    c, s = np.cos(facing), np.sin(facing)
    Rz = np.zeros((len(Ts), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = np.ascontiguousarray(Ts[:, :3, :3])
    cos = (np.einsum("nkij,nij->nk", np.einsum("nab,kbc->nkac", Rz, _SEEDS), R) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0)).min(axis=1)


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _corners(T: np.ndarray, boxes) -> np.ndarray:
    """(8 * len(boxes), 3) corners of ``boxes`` (in hand_palm_link) with the palm at ``T``."""
    return np.concatenate([transform(T @ T_box, _SIGNS * half) for _, T_box, half in boxes])


def _swept_hits(points_palm: np.ndarray, boxes, back_m: float, margin: float) -> int:
    """How many palm-frame points a box (grown by ``margin``) sweeps as the palm comes in from ``back_m`` back.

    A point at ``p`` in the grasp's palm frame sits at ``p + s z`` in the palm's frame
    ``s`` back along the approach; it is hit when that segment (s in [0, back_m]) meets a
    box (the slab test, in each box's own axes).
    """
    hit = np.zeros(len(points_palm), dtype=bool)
    for _, T_box, half in boxes:
        R = T_box[:3, :3]
        start = (points_palm - T_box[:3, 3]) @ R  # s = 0, in the box's axes
        step = back_m * R[2]  # palm z in the box's axes, times the length
        lim = half + margin
        lo, hi = np.zeros(len(start)), np.ones(len(start))
        for k in range(3):
            if abs(step[k]) < 1e-12:
                inside = np.abs(start[:, k]) <= lim[k]
                lo = np.where(inside, lo, 1.0)
                hi = np.where(inside, hi, 0.0)
                continue
            t0 = (-lim[k] - start[:, k]) / step[k]
            t1 = (lim[k] - start[:, k]) / step[k]
            lo = np.maximum(lo, np.minimum(t0, t1))
            hi = np.minimum(hi, np.maximum(t0, t1))
        hit |= lo <= hi
    return int(hit.sum())


@lru_cache(maxsize=512)
def _hand_corners(opening_m: float, pad_touch_m: float, clearance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The corners of the hand's boxes at ``opening_m`` in hand_palm_link, and each corner's floor.

    The floor is how high above the table top a corner must stay: the pads may run along it
    (``-pad_touch_m``: flat objects), the palm and the proximal links keep ``clearance_m``.
    """
    boxes = gripper_link_boxes(opening_m)
    corners = _corners(np.eye(4), boxes)
    floor = np.repeat([-pad_touch_m if link in PAD_LINKS else clearance_m for link, _, _ in boxes], 8)
    corners.flags.writeable = floor.flags.writeable = False
    return corners, floor


@lru_cache(maxsize=8)
def _path_steps(pregrasp_m: float, step_m: float) -> np.ndarray:
    """Offsets (m, 0 and negative) along the approach from the grasp back to the pre-grasp."""
    steps = max(1, int(np.ceil(pregrasp_m / step_m)))
    back = -np.linspace(0.0, pregrasp_m, steps + 1)
    back.flags.writeable = False
    return back


_EDGES = np.array([(i, i | bit) for bit in (1, 2, 4) for i in range(8) if not i & bit])


def _into_table(corners: np.ndarray, heights: np.ndarray, footprint) -> bool:
    """Whether any box (8 corners each, ``heights`` above its allowed floor) goes below that floor over the table.

    The part of a box below its floor is a convex piece; it is over the table when its
    x-y extent (the low corners and the points where the box's edges cross the floor)
    overlaps the table's footprint. A box straddling the table's edge counts even when all
    its low corners lie beyond it.
    """
    x0, x1, y0, y1 = footprint
    h = heights.reshape(-1, 8)
    low = h < 0
    some = low.any(axis=1)
    if not some.any():
        return False
    below = corners[low.ravel()]
    if np.any((below[:, 0] > x0) & (below[:, 0] < x1) & (below[:, 1] > y0) & (below[:, 1] < y1)):
        return True  # a corner under the floor lies over the table: that piece overlaps it
    c, h, low = corners.reshape(-1, 8, 3)[some, :, :2], h[some], low[some]
    a, b = _EDGES[:, 0], _EDGES[:, 1]
    cross = low[:, a] != low[:, b]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, h[:, a] / (h[:, a] - h[:, b]), np.nan)
    on_edges = c[:, a] + t[..., None] * (c[:, b] - c[:, a])  # NaN where the edge does not cross
    pts = np.concatenate([np.where(low[..., None], c, np.nan), on_edges], axis=1)
    lo, hi = np.nanmin(pts, axis=1), np.nanmax(pts, axis=1)
    return bool(np.any((lo[:, 0] < x1) & (hi[:, 0] > x0) & (lo[:, 1] < y1) & (hi[:, 1] > y0)))


def _inside(points_palm: np.ndarray, boxes, margin: float) -> int:
    """How many palm-frame points lie inside any box grown by ``margin``."""
    hit = np.zeros(len(points_palm), dtype=bool)
    for _, T_box, half in boxes:
        local = (points_palm - T_box[:3, 3]) @ T_box[:3, :3]
        hit |= np.all(np.abs(local) <= half + margin, axis=1)
    return int(hit.sum())


class IKCache:
    """Whole-body IK verdicts (see :meth:`GraspChooser.reachable`) by quantised palm pose and table footprint
    (least recently used dropped).
    """

    def __init__(self, size: int, step_m: float = 0.01, step_deg: float = 5.0):
        self.size, self.step_m, self.step_rad = size, step_m, np.radians(step_deg)
        self._items: OrderedDict[tuple, int] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def key(self, T: np.ndarray, footprint) -> tuple:
        from scipy.spatial.transform import Rotation

        rotvec = Rotation.from_matrix(T[:3, :3]).as_rotvec()
        return (
            tuple(np.round(T[:3, 3] / self.step_m).astype(int)),
            tuple(np.round(rotvec / self.step_rad).astype(int)),
            tuple(np.round(np.asarray(footprint) / self.step_m).astype(int)),
        )

    def get(self, key: tuple) -> int | None:
        with self._lock:
            value = self._items.get(key)
            if value is None:
                self.misses += 1
            else:
                self.hits += 1
                self._items.move_to_end(key)
            return value

    def put(self, key: tuple, value: int) -> None:
        if self.size <= 0:
            return
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


class GraspChooser:
    """Ranks the grasps of a detection by what the HSR can do in this scene.

    Args:
        config: gripper geometry, clearances, IK settings.
        cache: shared IK verdicts (a new one of ``config.ik_cache`` entries by default).
    """

    def __init__(self, config: ChooseConfig = ChooseConfig(), cache: IKCache | None = None):
        self.config = config
        self.cache = cache if cache is not None else IKCache(config.ik_cache, config.ik_cache_m, config.ik_cache_deg)

    def _clear_many(self, Ts: np.ndarray, openings, plane, others_tree, own_base: np.ndarray) -> np.ndarray:
        """Whether the hand is clear all the way from the pre-grasp to the grasp, for (K, 4, 4) palm poses: (K,) bool.

        The palm moves straight along its approach (z), as the robot moves it: the table is
        checked at ``path_step_m`` steps of that path (a box can cross the table's edge below
        its top between two clear ends), the other clusters against the whole swept boxes, and
        the hand may not cut into the object itself (``own_base``, more than
        ``own_penetration_points`` of its points inside a box).
        """
        c = self.config
        openings = [float(o) for o in openings]
        clear = np.ones(len(Ts), dtype=bool)
        if not len(Ts):
            return clear
        hands = [_hand_corners(o, c.pad_table_touch_m, c.table_clearance_m) for o in openings]
        back = _path_steps(c.pregrasp_m, c.path_step_m)
        local = np.stack([corners for corners, _ in hands])  # (K, C, 3)
        grasp_corners = np.matmul(local, np.ascontiguousarray(Ts[:, :3, :3].transpose(0, 2, 1))) + Ts[:, None, :3, 3]
        corners = grasp_corners[:, None] + back[None, :, None, None] * Ts[:, None, None, :3, 2]  # (K, S, C, 3)
        floors = np.stack([floor for _, floor in hands])[:, None, :]  # (K, 1, C): the same at every step
        heights = (plane.height(corners.reshape(-1, 3)).reshape(corners.shape[:3]) - floors).reshape(len(Ts), -1)
        corners = corners.reshape(len(Ts), -1, 3)
        low = heights < 0
        x0, x1, y0, y1 = plane.footprint
        over = (corners[..., 0] > x0) & (corners[..., 0] < x1) & (corners[..., 1] > y0) & (corners[..., 1] < y1)
        clear[(low & over).any(axis=1)] = (
            False  # a corner under its floor over the table (``_into_table``'s first test)
        )
        for k in np.flatnonzero(clear & low.any(axis=1)):  # the rest with a corner under its floor: the full test
            clear[k] = not _into_table(corners[k], heights[k], plane.footprint)
        if others_tree is not None:
            for k in np.flatnonzero(clear):
                T = Ts[k]
                reach = float(np.linalg.norm(grasp_corners[k] - T[:3, 3], axis=1).max()) + c.other_clearance_m
                ends = T[:3, 3] - np.array([0.0, c.pregrasp_m]).reshape(2, 1) * T[:3, 2]
                near = sorted(set().union(*(others_tree.query_ball_point(e, r=reach + c.pregrasp_m / 2) for e in ends)))
                boxes = gripper_link_boxes(openings[k])
                if near and _swept_hits(to_frame(T, others_tree.data[near]), boxes, c.pregrasp_m, c.other_clearance_m):
                    clear[k] = False
        todo = np.flatnonzero(clear)
        if len(todo):
            own = _local_many(Ts[todo], own_base)
            # only points within the bounds of the hand's corners can be in a box
            lo, hi = local[todo].min(axis=1)[:, None], local[todo].max(axis=1)[:, None]
            near = np.all((own >= lo) & (own <= hi), axis=2)
            for j in np.flatnonzero(near.sum(axis=1) > c.own_penetration_points):  # fewer cannot be too many
                k = todo[j]
                clear[k] = _inside(own[j][near[j]], gripper_link_boxes(openings[k]), 0.0) <= c.own_penetration_points
        return clear

    def _arm_collisions(self, plane, others_tree):
        """``collisions(q, shift=None)``: the arm's links at posture ``q`` (moved by ``shift``, world
        metres, when given) against the table and the other clusters, one line per hit.

        The pre-grasp posture differs from the grasp's only in base x, y and arm lift, which
        move every arm link by the same world translation: it is checked as the grasp's link
        points shifted, the forward kinematics of the last posture kept for it.
        """
        c = self.config
        x0, x1, y0, y1 = plane.footprint
        shapes = _arm_points(c.arm_points_m)
        links = [link for link, _ in shapes]
        last: dict = {}

        def collisions(q, shift=None) -> list[str]:
            key = tuple(q.items())
            if last.get("q") != key:
                poses = forward_kinematics_many(links, q)
                last["q"], last["points"] = key, [transform(T, local) for (_, local), T in zip(shapes, poses)]
            hits = []
            for link, pts in zip(links, last["points"]):
                if shift is not None:
                    pts = pts + shift
                over = (pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1)
                if (plane.height(pts[over]) < c.arm_clearance_m).any():
                    hits.append(f"{link} with the table")
                elif others_tree is not None and any(others_tree.query_ball_point(pts, r=c.arm_clearance_m)):
                    hits.append(f"{link} with another object")
            return hits

        return collisions

    def reachable(self, T_base_palm: np.ndarray, plane, others_tree) -> int:
        """Whether the whole-body IK reaches ``T_base_palm`` clear of the table and the other clusters (cached).

        Returns 2 when the base gets there by a straight drive, 1 when only by going round the
        table (its far side: how far the table reaches there the camera may not have seen), 0
        when not at all.
        """
        key = self.cache.key(T_base_palm, plane.footprint)
        known = self.cache.get(key)
        if known is not None:
            return known
        collisions = self._arm_collisions(plane, others_tree)

        def blocked(q) -> list[str]:  # at the grasp, then at the pre-grasp: a solution must clear both
            return collisions(q) or ([] if self._pregrasp_clear(q, T_base_palm, plane, collisions) else ["pre-grasp"])

        result = whole_body_ik(
            T_base_palm,
            base_xy=(0.0, 0.0),
            footprints=[plane.footprint],
            collisions=blocked,
            config=self.config.ik,
            prefer_clear_path=True,
        )
        verdict = (2 if result.path_clear else 1) if result.success else 0
        self.cache.put(key, verdict)
        return verdict

    def _pregrasp_clear(self, q, T_base_palm, plane, collisions) -> bool:
        """Whether the pre-grasp posture is clear too: the grasp's joints moved back along the approach.

        The HSR reaches the pre-grasp from the grasp's joints by moving the base (horizontal
        part) and the arm lift (vertical part), so an approach that leans back towards the
        robot pushes the base into the table there, and one that drops steeply needs lift.
        """
        back = -self.config.pregrasp_m * T_base_palm[:3, 2]
        lift = JOINTS_BY_NAME["arm_lift_joint"]
        if not lift.lower <= q["arm_lift_joint"] + back[2] <= lift.upper:
            return False
        clearance = self.config.ik.base_clearance_m
        if base_penetration(q["odom_x"] + back[0], q["odom_y"] + back[1], [plane.footprint], clearance).any():
            return False
        return not collisions(q, back)  # base x, y and lift moved: the arm moved by ``back``

    def candidates(
        self,
        detection,
        plane,
        others_tree,
        spins_deg=(0.0,),
        limit: int | None = None,
        square: bool = True,
        view: SceneView | None = None,
        memo: dict | None = None,
    ) -> list[Candidate]:
        """Every grasp of every pose of ``detection`` that passes the opening and clearance checks, best first.

        ``spins_deg``: each grasp also turned this much about its approach axis (the closing
        direction turns; a spun grasp gives up ``spin_weight`` per radian). ``limit``: stop
        once this many distinct candidates passed (they are checked in the order of their
        utility before centring, which centring changes only a little). ``square``: square each
        grasp up (:func:`_squared`; one whose squared pose climbs or is blocked is dropped).
        ``view``: the frame, for the seen-through check (:func:`_seen_through`); None skips it.
        ``memo``: shared by the passes over one detection (:meth:`choose`): a pose that squaring
        leaves as it is is settled once for all of them.
        """
        c = self.config
        model = detection.model
        flips = (False, True) if c.flip_palm else (False,)
        max_up = np.sin(np.radians(c.max_approach_up_deg))
        centroid = model.dense.mean(axis=0)
        raw = []
        tilts = tuple(c.tilts_deg)
        for k, pose in enumerate(detection.poses):
            centre = pose.T_base_object[:3, :3] @ centroid + pose.T_base_object[:3, 3]
            for g, grasp in enumerate(model.grasps):
                if not 0.0 < grasp.opening_m <= MAX_OPENING_M:
                    continue
                T0 = pose.T_base_object @ grasp.T_object_palm
                tilted = {}  # (flip, spin) -> the grasp at every tilt, (len(tilts), 4, 4)
                for flip in flips:
                    for spin in spins_deg:
                        T = T0 @ _spin(spin) if spin else T0
                        if flip:
                            T = T @ _HALF_TURN_Z
                        turned = np.matmul(T[None], _tilts(tilts, _pivot_depth(T, centre, grasp.opening_m, c)))
                        turned[[i for i, tilt in enumerate(tilts) if not tilt]] = T
                        tilted[flip, spin] = turned
                order = [(flip, i, spin) for flip in flips for i in range(len(tilts)) for spin in spins_deg]
                poses = np.stack([tilted[flip, spin][i] for flip, i, spin in order])
                postures = _posture_distances(poses)
                for (flip, i, spin), T, posture in zip(order, poses, postures):
                    if T[2, 2] > max_up:
                        continue
                    tilt = tilts[i]
                    cost = c.tilt_weight * np.radians(abs(tilt)) + c.spin_weight * np.radians(abs(spin))
                    estimate = pose.verdict.score - cost - c.posture_weight * posture
                    raw.append((estimate, cost, k, g, grasp, flip, tilt, spin, T))
        raw.sort(key=lambda r: -r[0])
        own: dict[int, tuple] = {}  # pose -> its model points and normals in the base frame, centroid, view flags
        out: list[Candidate] = []
        done, block = 0, 8
        while done < len(raw) and (limit is None or len(out) < limit):
            # settled a block at a time, in array passes; the blocks grow (most detections stop early)
            items = raw[done : done + block]
            done, block = done + len(items), min(2 * block, 64)
            for (_, cost, k, _, grasp, _, tilt, spin, _), (turn, settled) in zip(
                items, self._settle_block(items, detection, own, square, memo, plane, others_tree, view)
            ):
                if limit is not None and len(out) >= limit:
                    break
                if settled is None:
                    continue
                T, opening, slide, along, passes = settled
                if _repeats(T, out, c) or not passes:
                    continue
                pose = detection.poses[k]
                out.append(
                    Candidate(
                        k,
                        f"{grasp.source}{f' tilt{tilt:+.0f}' if tilt else ''}{f' spin{spin:+.0f}' if spin else ''}"
                        f"{f' square{turn:+.1f}'.rstrip('0').rstrip('.') if turn else ''}"
                        f"{f' deeper{slide * 1000:.0f}mm' if slide else ''}"
                        f"{f' along{along * 1000:+.0f}mm' if along else ''}",
                        pose.T_base_object,
                        T,
                        opening,
                        pose.verdict.score,
                        pose.verdict.score - cost - c.posture_weight * posture_distance(T),
                        None,
                    )
                )
        return sorted(out, key=lambda cand: -cand.utility)

    def _settle_block(self, items, detection, own: dict, square: bool, memo, plane, others_tree, view) -> list:
        """(squaring turn, :meth:`_settled_many` result or None) of each raw candidate of ``items``, in their order.

        None also where the squared pose climbs too steeply. ``own`` caches each pose's model
        points (filled here); ``memo`` (see :meth:`candidates`) is read and filled.
        """
        c = self.config
        max_up = np.sin(np.radians(c.max_approach_up_deg))
        model = detection.model
        results: list = [(0.0, None)] * len(items)
        todo: dict[int, list] = {}
        squared: dict[int, tuple[np.ndarray, float]] = {}
        groups: dict[tuple, list[int]] = {}
        for j, (_, _, k, _, grasp, _, _, _, _) in enumerate(items):
            if k not in own:
                T_bo = detection.poses[k].T_base_object
                points, normals = transform(T_bo, model.dense), rotate(T_bo, model.dense_normals)
                flags = _view_flags(points, normals, view, c) if view is not None else None
                own[k] = (points, normals, points.mean(axis=0), flags)
            groups.setdefault((k, grasp.opening_m), []).append(j)
        if square:  # one pose and opening at a time: the same turns
            for (k, opening), js in groups.items():
                poses, turns = _squared_many(np.stack([items[j][8] for j in js]), opening, own[k][0], c)
                squared.update((j, (poses[i], float(turns[i]))) for i, j in enumerate(js))
        for j, (_, _, k, g, grasp, flip, tilt, spin, T) in enumerate(items):
            opening, turn = grasp.opening_m, 0.0
            if square:
                if squared[j][1] != 0.0:
                    T, turn = squared[j]
                if T[2, 2] > max_up:
                    continue
            key = (k, g, flip, tilt, spin) if memo is not None and turn == 0.0 else None
            if key is not None and key in memo:
                results[j] = (turn, memo[key])  # the same pose settled by an earlier pass (squaring left it as it was)
                continue
            todo.setdefault(k, []).append((j, T, opening, turn, key))
        for k, entries in todo.items():
            points, normals, centre, flags = own[k]
            settled = self._settled_many(
                np.stack([e[1] for e in entries]),
                [e[2] for e in entries],
                points,
                normals,
                centre,
                plane,
                others_tree,
                view,
                flags,
            )
            for (j, _, _, turn, key), s in zip(entries, settled):
                results[j] = (turn, s)
                if key is not None:
                    memo[key] = s
        return results

    def _settled_many(self, Ts, openings, own, own_normals, own_centre, plane, others_tree, view, flags=None) -> list:
        """Candidate poses (K, 4, 4) centred, checked and slid: per pose (T, opening, slide, along, passes), or None.

        None: refused before the slides (its section is wider than the gripper opens, or the
        camera saw through the stored surface between its fingers). ``passes``: the settled
        pose is clear of the table, the other clusters and the object (a slid pose was
        checked when it was taken) and, when slid, not seen through. Depends only on the pose
        and the scene, so passes that meet the same pose share it. Each step is one set of
        array passes over all the poses still in play.
        """
        c = self.config
        T, opening = np.array(Ts, dtype=np.float64), np.array(openings, dtype=np.float64)
        alive = np.ones(len(T), dtype=bool)
        if c.centre_fingers:
            T, opening, alive = _centred_many(T, opening, own, c)
        if view is not None and alive.any():
            # before the slides too: they may carry it off the surface that is not there
            idx = np.flatnonzero(alive)
            alive[idx[_seen_through_many(T[idx], opening[idx], own, own_normals, view, c, flags)]] = False
        out: list = [None] * len(T)
        idx = np.flatnonzero(alive)
        if not len(idx):
            return out
        T, opening = T[idx], opening[idx]
        slide = _deepening_many(T, opening, own, c)
        deepen = np.flatnonzero(slide > 0.0)
        if len(deepen):
            deep = T[deepen].copy()
            deep[:, :3, 3] = T[deepen, :3, 3] + slide[deepen, None] * T[deepen, :3, 2]
            deep_opening, ok = opening[deepen], np.ones(len(deepen), dtype=bool)
            if c.centre_fingers:
                deep, deep_opening, ok = _centred_many(deep, deep_opening, own, c)
            take = np.zeros(len(deepen), dtype=bool)
            take[ok] = self._clear_many(deep[ok], deep_opening[ok], plane, others_tree, own)
            T[deepen[take]], opening[deepen[take]] = deep[take], deep_opening[take]
            slide[deepen[~take]] = 0.0
        T, opening, along = _toward_centre_many(
            T, opening, own, own_centre, lambda T_, o_: self._clear_many(T_, o_, plane, others_tree, own), c
        )
        moved = (slide != 0.0) | (along != 0.0)
        passes = np.zeros(len(T), dtype=bool)
        if moved.any():  # checked clear when taken
            passes[moved] = (
                True
                if view is None
                else ~_seen_through_many(T[moved], opening[moved], own, own_normals, view, c, flags)
            )
        if not moved.all():
            passes[~moved] = self._clear_many(T[~moved], opening[~moved], plane, others_tree, own)
        for j, k in enumerate(idx):
            out[k] = (T[j], float(opening[j]), float(slide[j]), float(along[j]), bool(passes[j]))
        return out

    def choose(self, detection, plane, others_tree, view: SceneView | None = None) -> list[Candidate]:
        """The candidates of :meth:`candidates`, the best ``ik_checks`` checked with IK: reachable first.

        The grasps are squared up first (:func:`_squared`). When the IK reached none of them (or
        there were none), the next of these is ranked and checked the same way: the grasps as
        taught (not squared), then turned about their approach axes (``spins_deg``: a person's
        pinch across a box's diagonal becomes one across its faces, which the robot may reach
        where the taught one fails), squared, then not.
        """
        c = self.config
        limit = c.ik_checks + c.max_per_object  # more are never checked nor returned
        squares = (True, False) if c.square_deg > 0 and c.square_axes else (False,)
        spins = tuple(s for s in c.spins_deg if s)
        passes = [((0.0,), sq) for sq in squares] + ([(spins, sq) for sq in squares] if spins else [])
        reachable, unchecked, memo = [], [], {}
        for spin, sq in passes:
            ranked = self.candidates(detection, plane, others_tree, spin, limit=limit, square=sq, view=view, memo=memo)
            found, more = self._check(ranked, plane, others_tree)
            reachable, unchecked = found, unchecked + more
            if reachable or (c.ik_checks == 0 and unchecked):  # reached, or the IK was not asked and some passed
                break
        return (reachable + unchecked)[: c.max_per_object]

    def _check(self, ranked: list[Candidate], plane, others_tree) -> tuple[list[Candidate], list[Candidate]]:
        """The best ``ik_checks`` of ``ranked`` checked with IK: (reachable, the rest not checked).

        Reachable ones the base gets to by a straight drive come first (they count towards
        ``ik_successes``), then those it reaches only round the table.
        """
        c = self.config
        straight, round_about, unchecked, checks = [], [], [], 0
        for cand in ranked:
            if checks < c.ik_checks and len(straight) < c.ik_successes:
                checks += 1
                verdict = self.reachable(cand.T_base_palm, plane, others_tree)
                if verdict:
                    (straight if verdict == 2 else round_about).append(_with(cand, True))
                continue
            unchecked.append(cand)
        return straight + round_about, unchecked


def _local_many(Ts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(K, N, 3): ``points`` in each of the frames (K, 4, 4) stand for (:func:`grasper.transforms.to_frame` of each).

    ``p R - t R`` for every frame in one matrix product (N, 3) x (3, 3K): a product per frame
    of ``(p - t) R`` made a (K, N, 3) difference first and cost 4-10 times as much.
    """
    K, R = len(Ts), Ts[:, :3, :3]
    out = (np.asarray(points, dtype=np.float64) @ np.ascontiguousarray(R.transpose(1, 0, 2)).reshape(3, 3 * K)).reshape(
        -1, K, 3
    )
    out -= np.einsum("kj,kji->ki", Ts[:, :3, 3], R)
    return out.transpose(1, 0, 2)


def _depths(openings) -> np.ndarray:
    """How far in front of the palm the fingertips reach at each opening, at least 1 cm."""
    return np.maximum(fingertip_depths(openings), 0.01)


def _centred(T: np.ndarray, opening_m: float, own_base: np.ndarray, config: ChooseConfig):
    """``T`` slid along its closing (y) axis to the middle of the object's cross-section between the fingers.

    The cross-section: the object's model points in the fingers' band (within half a finger's
    width of the closing plane, between the palm and the fingertips). Returns the new palm
    pose and the opening (widened to the cross-section plus ``centre_margin_m`` when needed),
    or ``(T, None)`` when the cross-section is wider than the gripper opens.
    """
    Ts, openings, ok = _centred_many(np.asarray(T, dtype=np.float64)[None], np.array([opening_m]), own_base, config)
    return Ts[0], (float(openings[0]) if ok[0] else None)


def _slab(local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pose, point) indices, pose-major, of the points within half a finger's width of each pose's
    closing plane: every test between the fingers looks at these alone.
    """
    return np.nonzero(np.abs(local[..., 0]) < PAD_WIDTH_M / 2)


def _lowest_highest(k: np.ndarray, values: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Per pose 0..K-1, the lowest and the highest of ``values`` whose pose is ``k`` (sorted):
    inf and -inf where it has none.
    """
    lo, hi = np.full(K, np.inf), np.full(K, -np.inf)
    if len(k):
        starts = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))
        lo[k[starts]] = np.minimum.reduceat(values, starts)
        hi[k[starts]] = np.maximum.reduceat(values, starts)
    return lo, hi


def _centred_many(Ts: np.ndarray, openings: np.ndarray, own_base: np.ndarray, config: ChooseConfig):
    """:func:`_centred` of (K, 4, 4) palm poses: (poses, openings, ok), ok False where the section is too wide."""
    local = _local_many(Ts, own_base)
    # The band is set by x and z alone, which a slide along y keeps: one slide centres it.
    k, n = _slab(local)
    z = local[k, n, 2]
    inside = (z > 0.0) & (z < _depths(openings)[k])
    lo, hi = _lowest_highest(k[inside], local[k[inside], n[inside], 1], len(Ts))
    Ts, openings, ok = Ts.copy(), np.array(openings, dtype=np.float64), np.ones(len(Ts), dtype=bool)
    h = np.flatnonzero(np.isfinite(lo))
    if len(h):
        lo, hi = lo[h], hi[h]
        Ts[h, :3, 3] = Ts[h, :3, 3] + ((lo + hi) / 2)[:, None] * Ts[h, :3, 1]
        need = hi - lo + config.centre_margin_m
        ok[h] = need <= MAX_OPENING_M
        openings[h] = np.where(ok[h], np.maximum(openings[h], need), openings[h])
    return Ts, openings, ok


def _toward_centre(T: np.ndarray, opening_m: float, own_base: np.ndarray, centroid: np.ndarray, clear, config):
    """``T`` slid along its x (across the fingers) towards ``centroid``: (palm pose, opening, slide m).

    The slide is the centroid's offset along x, at most ``toward_centre_max_m`` (then half of
    it); the slid grasp is re-centred on the section there (:func:`_centred`) and taken when
    that section fits the gripper and ``clear(T, opening)`` says it is clear. Otherwise, or
    when the offset is under ``toward_centre_min_m``, ``T`` stays.
    """

    def clear_many(Ts, openings):
        return np.array([bool(clear(T_, float(o))) for T_, o in zip(Ts, openings)], dtype=bool)

    Ts, openings, along = _toward_centre_many(
        np.asarray(T, dtype=np.float64)[None], np.array([opening_m]), own_base, centroid, clear_many, config
    )
    return Ts[0], float(openings[0]), float(along[0])


def _toward_centre_many(Ts, openings, own_base, centroid, clear_many, config):
    """:func:`_toward_centre` of (K, 4, 4) palm poses; ``clear_many(poses, openings)`` gives (K,) bool."""
    limit = config.toward_centre_max_m
    Ts, openings, along = Ts.copy(), np.array(openings, dtype=np.float64), np.zeros(len(Ts))
    if limit <= 0:
        return Ts, openings, along
    centroid = np.asarray(centroid)
    want = np.array([float(np.clip((centroid - T[:3, 3]) @ T[:3, 0], -limit, limit)) for T in Ts])
    todo = np.flatnonzero(np.abs(want) >= config.toward_centre_min_m)
    for half in (False, True):  # the whole offset, then half of it
        if not len(todo):
            break
        step = want[todo] / 2 if half else want[todo]
        moved = Ts[todo].copy()
        moved[:, :3, 3] = Ts[todo, :3, 3] + step[:, None] * Ts[todo, :3, 0]
        moved_openings, ok = openings[todo], np.ones(len(todo), dtype=bool)
        if config.centre_fingers:
            moved, moved_openings, ok = _centred_many(moved, moved_openings, own_base, config)
        good = np.zeros(len(todo), dtype=bool)
        if ok.any():
            good[ok] = clear_many(moved[ok], moved_openings[ok])
        taken = todo[good]
        Ts[taken], openings[taken], along[taken] = moved[good], moved_openings[good], step[good]
        todo = todo[~good]
    return Ts, openings, along


def _deepening(T: np.ndarray, opening_m: float, own_base: np.ndarray, config) -> float:
    """How far (m) to slide ``T`` along its approach so its fingertips pass the section's widest part.

    The section: the object's model points within half a finger's width of the closing plane
    and within the opening, from the palm to ``deepen_max_m`` past the fingertips, its width
    (extent along the closing axis) measured in ``deepen_bin_m`` steps of depth. The nearest
    depth at which it reaches ``engage_width`` of its widest is where the fingers must reach
    past by ``engage_m``. 0 when they already do (a box's flat sides), when too few points lie
    there, or with ``engage_m`` None.
    """
    return float(_deepening_many(np.asarray(T, dtype=np.float64)[None], np.array([opening_m]), own_base, config)[0])


def _deepening_many(Ts: np.ndarray, openings: np.ndarray, own_base: np.ndarray, config) -> np.ndarray:
    """:func:`_deepening` of (K, 4, 4) palm poses: (K,) slides (m)."""
    slides = np.zeros(len(Ts))
    if config.engage_m is None or config.deepen_max_m <= 0 or not len(Ts):
        return slides
    depth = _depths(openings)
    local = _local_many(Ts, own_base)
    k, n = _slab(local)
    y, z = local[k, n, 1], local[k, n, 2]
    keep = (np.abs(y) <= np.asarray(openings)[k] / 2) & (z > 0.0) & (z < (depth + config.deepen_max_m)[k])
    k, y, z = k[keep], y[keep], z[keep]
    counts = np.bincount(k, minlength=len(Ts))
    rows = np.flatnonzero(counts >= 10)
    if not len(rows):
        return slides
    enough = counts[k] >= 10
    k, y, z = k[enough], y[enough], z[enough]
    k = np.cumsum(counts >= 10)[k] - 1  # the pose's place among ``rows``
    step = config.deepen_bin_m
    bins = np.floor(z / step).astype(np.int64)
    width = int(bins.max()) + 1
    key = k * width + bins  # one (candidate, depth bin) cell each
    cells = len(rows) * width
    count = np.bincount(key, minlength=cells).reshape(len(rows), width)
    lo, hi = np.full(cells, np.inf), np.full(cells, -np.inf)
    np.minimum.at(lo, key, y)
    np.maximum.at(hi, key, y)
    full = count >= 3  # a width needs 3 points in its bin
    widths = np.where(full, (hi - lo).reshape(len(rows), width), -np.inf)
    some = full.any(axis=1)
    wide = full & (widths >= config.engage_width * widths.max(axis=1)[:, None])
    nearest = np.argmax(wide, axis=1)  # the first bin as wide as that
    need = (nearest + 0.5) * step + config.engage_m - depth[rows]
    slides[rows[some]] = np.minimum(np.maximum(need, 0.0), config.deepen_max_m)[some]
    return slides


def _seen_through(
    T: np.ndarray,
    opening_m: float,
    own_base: np.ndarray,
    own_normals: np.ndarray,
    view: SceneView,
    config,
    flags: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> bool:
    """Whether the camera saw through the stored surface between the fingers of ``T``.

    The object's model points between the fingers (within half a finger's width of the
    closing plane, between the palm and the fingertips, within the opening) that face the
    camera are compared with the frame's depth at their pixels: seen through where the sensor
    read farther than the point (beyond the tolerance), agreeing where it read the point's
    depth; points hidden behind something nearer, outside the image or without a reading say
    nothing. True when at least ``seen_through_min_points`` were compared and the seen-through
    share reaches ``seen_through_fraction``. ``flags``: :func:`_view_flags` of these points
    (they hold for every grasp of one pose; computed here when None).
    """
    T = np.asarray(T, dtype=np.float64)[None]
    return bool(_seen_through_many(T, np.array([opening_m]), own_base, own_normals, view, config, flags)[0])


def _seen_through_many(Ts, openings, own_base, own_normals, view: SceneView, config, flags=None) -> np.ndarray:
    """:func:`_seen_through` of (K, 4, 4) palm poses: (K,) bool."""
    if config.seen_through_fraction is None:
        return np.zeros(len(Ts), dtype=bool)
    local = _local_many(Ts, own_base)
    k, n = _slab(local)
    y, z = local[k, n, 1], local[k, n, 2]
    band = (z > 0.0) & (z < _depths(openings)[k]) & (np.abs(y) <= np.asarray(openings)[k] / 2)
    k, n = k[band], n[band]
    facing, through, agree = flags if flags is not None else _view_flags(own_base, own_normals, view, config)
    least = config.seen_through_min_points
    K = len(Ts)
    seen_through = np.bincount(k[through[n]], minlength=K)
    compared = seen_through + np.bincount(k[agree[n]], minlength=K)
    return (
        (np.bincount(k[facing[n]], minlength=K) >= least)
        & (compared >= least)
        & (seen_through >= config.seen_through_fraction * compared)
    )


def _view_flags(own_base: np.ndarray, own_normals: np.ndarray, view: SceneView, config):
    """Per model point (base frame, posed): (faces the camera, seen through, agrees with the depth).

    What :func:`_seen_through` counts over the points between the fingers; it depends on the
    pose and the frame only, not on the grasp.
    """
    p = transform(view.T_camera_base, own_base)
    n = rotate(view.T_camera_base, own_normals)
    facing = (np.einsum("ij,ij->i", p, n) < 0) & (p[:, 2] > 1e-3)
    k = view.intrinsics
    h, w = view.depth_m.shape
    z = np.where(facing, p[:, 2], 1.0)
    u = np.rint(k.fx * p[:, 0] / z + k.cx).astype(np.int64)
    v = np.rint(k.fy * p[:, 1] / z + k.cy).astype(np.int64)
    inside = facing & (u >= 0) & (v >= 0) & (u < w) & (v < h)
    measured = np.zeros(len(p))
    measured[inside] = view.depth_m[v[inside], u[inside]].astype(np.float64)
    tol = config.seen_through_m + config.seen_through_rel * z
    through = inside & (measured > 0) & (measured > z + tol)
    agree = inside & (measured > 0) & (np.abs(measured - z) <= tol)
    return facing, through, agree


def _squared(T: np.ndarray, opening_m: float, own_base: np.ndarray, config: ChooseConfig) -> tuple[np.ndarray, float]:
    """``T`` turned through the pinch point to where the object's section between the fingers is narrowest.

    Turns of up to ``square_deg`` either way in ``square_step_deg`` steps are tried about each
    axis of ``square_axes`` alone (the finger axis x, the approach axis z); one is taken when the
    section narrows by more than ``square_slack_m`` per 10 degrees of it (so a round section
    keeps the taught grasp; of equal ones, the first in that order). Returns the palm pose and
    the turn taken (degrees, 0 for none).
    """
    Ts, turns = _squared_many(np.asarray(T, dtype=np.float64)[None], opening_m, own_base, config)
    return (T, 0.0) if turns[0] == 0.0 else (Ts[0], float(turns[0]))


def _squared_many(Ts: np.ndarray, opening_m: float, own_base: np.ndarray, config: ChooseConfig):
    """:func:`_squared` of (K, 4, 4) palm poses at one opening: (poses, turns in degrees).

    A turn about the palm's x or z axis through the pinch point moves a point's palm-frame
    coordinates in the plane of the other two, so every turn's section comes from the points'
    coordinates in the unturned frame: a turn about x keeps each point's x, so only the
    points already within half a finger's width of the closing plane are turned.
    """
    depth = max(fingertip_depth(opening_m), 0.01)
    half_x = PAD_WIDTH_M / 2
    turns, motions = _square_turns(config.square_step_deg, config.square_deg, tuple(config.square_axes), depth)
    out, taken = Ts.copy(), np.zeros(len(Ts))
    if not len(Ts):
        return out, taken
    local = _local_many(Ts, own_base)
    about_x = all(axis == 0 for axis, _ in turns)
    k, n = np.nonzero(np.abs(local[..., 0]) < half_x) if about_x else np.nonzero(np.ones(local.shape[:2], dtype=bool))
    if not len(k):
        return out, taken
    x0, y0, z0 = local[k, n, 0], local[k, n, 1], local[k, n, 2] - depth  # z about the pinch point
    a = np.radians([deg for _, deg in turns])
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    axis = np.array([axis for axis, _ in turns])[:, None]
    if about_x:  # the inverse turn of each point: x stays, and is within the band already
        y, z = np.empty((1 + len(turns), len(k))), np.empty((1 + len(turns), len(k)))
        y[0], z[0] = y0, z0
        np.multiply(c, y0, out=y[1:])
        y[1:] += s * z0
        np.multiply(c, z0, out=z[1:])
        z[1:] -= s * y0
        band = z > -depth
        band &= z < 0.0
    else:
        x = np.concatenate([x0[None], np.where(axis == 0, x0, c * x0 + s * y0)])
        y = np.concatenate([y0[None], np.where(axis == 0, c * y0 + s * z0, c * y0 - s * x0)])
        z = np.concatenate([z0[None], np.where(axis == 0, c * z0 - s * y0, z0)])
        band = (z > -depth) & (z < 0.0) & (np.abs(x) < half_x)
    starts = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))  # each pose's points are consecutive
    rows = k[starts]
    found = np.logical_or.reduceat(band, starts, axis=1)
    lo = np.minimum.reduceat(np.where(band, y, np.inf), starts, axis=1)
    hi = np.maximum.reduceat(np.where(band, y, -np.inf), starts, axis=1)
    cost = hi - lo + config.square_slack_m * np.abs(np.array([0.0] + [deg for _, deg in turns]))[:, None] / 10.0
    cost[~found] = np.inf
    best = np.argmin(cost, axis=0)  # the first of equal ones; the taught pose (0) unless a turn is better
    for j in np.flatnonzero(found[0] & (best > 0)):
        out[rows[j]], taken[rows[j]] = Ts[rows[j]] @ motions[best[j] - 1], turns[best[j] - 1][1]
    return out, taken


_AXES = {"approach": 2, "fingers": 0}


@lru_cache(maxsize=64)
def _square_turns(step_deg: float, max_deg: float, axes: tuple[str, ...], depth_m: float):
    """The squaring turns, ((axis, degrees), ...), and their (K, 4, 4) motions about the pinch point."""
    steps = np.arange(step_deg, max_deg + 1e-9, step_deg)
    turns = tuple((_AXES[name], float(deg)) for name in axes for deg in np.concatenate([steps, -steps]))
    motions = np.stack([_about(axis, deg, depth_m) for axis, deg in turns]) if turns else np.zeros((0, 4, 4))
    motions.flags.writeable = False
    return turns, motions


def _about(axis: int, deg: float, depth_m: float) -> np.ndarray:
    """hand_palm_link turned ``deg`` about its ``axis`` (0: x, 2: z) through the pinch point ``depth_m`` along z."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    R = np.eye(4)
    if axis == 2:
        R[:2, :2] = [[c, -s], [s, c]]
    else:
        R[1:3, 1:3] = [[c, -s], [s, c]]
    to, back = np.eye(4), np.eye(4)
    to[2, 3], back[2, 3] = depth_m, -depth_m
    return to @ R @ back


@lru_cache(maxsize=4)
def _arm_points(spacing_m: float) -> tuple[tuple[str, np.ndarray], ...]:
    return tuple((link, surface_points(link, spacing_m)) for link in _ARM_LINKS)


def _spin(deg: float) -> np.ndarray:
    """hand_palm_link turned ``deg`` about its approach (z) axis: the closing direction turns."""
    a = np.radians(deg)
    R = np.eye(4)
    R[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return R


def _pivot_depth(T: np.ndarray, centre_base: np.ndarray, opening_m: float, config: ChooseConfig) -> float:
    """Where along the approach of ``T`` a tilt of it turns (m in front of the palm).

    At the fingertips, unless the grasp encloses the object's centre (it lies within
    ``tilt_about_centre_m`` of the approach axis across the fingers, between them and in front
    of the palm: a hand round a can's body): then at the centre, so that the tilted closing
    line still passes through it. A tilt about the fingertips swings a centre that sits deep
    in the hand across the fingers (a can 40 mm behind them moves 40 mm at 90 degrees) and the
    fingers close on a glancing chord, which a round body squeezes out of.
    """
    tip = fingertip_depth(opening_m)
    if config.tilt_about_centre_m <= 0:
        return tip
    c = T[:3, :3].T @ (np.asarray(centre_base) - T[:3, 3])  # the centre in the palm's frame
    if abs(c[0]) <= config.tilt_about_centre_m and abs(c[1]) <= opening_m / 2 and c[2] > 0.0:
        return float(np.clip(c[2], 0.01, tip))
    return tip


def _tilt(deg: float, depth_m: float) -> np.ndarray:
    """hand_palm_link turned ``deg`` about its closing (y) axis through the pinch point ``depth_m`` along z."""
    a = np.radians(deg)
    R = np.eye(4)
    R[[0, 0, 2, 2], [0, 2, 0, 2]] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    to, back = np.eye(4), np.eye(4)
    to[2, 3], back[2, 3] = depth_m, -depth_m
    return to @ R @ back


@lru_cache(maxsize=256)
def _tilts(degs: tuple[float, ...], depth_m: float) -> np.ndarray:
    """(len(degs), 4, 4): :func:`_tilt` of each angle about one pinch point (read-only, cached)."""
    out = np.stack([_tilt(deg, depth_m) for deg in degs])
    out.flags.writeable = False
    return out


def _repeats(T: np.ndarray, kept: list[Candidate], config: ChooseConfig) -> bool:
    """Whether palm pose ``T`` repeats a kept candidate's (symmetric poses often do)."""
    if not kept:
        return False
    cos = np.cos(np.radians(config.same_deg))
    positions = np.stack([k.T_base_palm[:3, 3] for k in kept])
    rotations = np.stack([k.T_base_palm[:3, :3] for k in kept])
    near = np.linalg.norm(positions - T[:3, 3], axis=1) < config.same_m
    turned = (np.einsum("kij,ij->k", rotations, T[:3, :3]) - 1) / 2 > cos
    return bool(np.any(near & turned))


def _with(cand: Candidate, reachable: bool) -> Candidate:
    return Candidate(
        cand.pose_index,
        cand.source,
        cand.T_base_object,
        cand.T_base_palm,
        cand.opening_m,
        cand.score,
        cand.utility,
        reachable,
    )
