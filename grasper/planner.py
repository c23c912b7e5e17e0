"""The grasper's core: a scene frame in, HSR grasps out, for every library object it finds.

Transport-free (the zenoh service wraps it): ``GraspPlanner(source, config)`` loads a
library version (features by record id, :mod:`grasper.models`) and has one public call,
:meth:`GraspPlanner.plan`. The stages, each its own module:

    scene       support plane and the clusters on it          grasper.scene
    shortlist   global descriptor, a few candidates each      grasper.descriptors
    match       local features, robust matching               grasper.matching
    refine      point-to-plane ICP                            grasper.refine
    verify      the posed model against the depth image        grasper.verify
    choose      grasps ranked by IK, clearance, opening        grasper.choose

It sees only the frame and the library: never simulator state or ground truth.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from demograsp.errors import NotFoundError
from demograsp.protocol import FoundObject, GraspResult
from grasper.choose import GraspChooser, IKCache, SceneView
from grasper.config import GrasperConfig
from grasper.localize import localize
from grasper.matching import make_matcher
from grasper.models import ModelCache, load_models
from grasper.scene import segment_scene

__all__ = ["GraspPlanner"]


class GraspPlanner:
    """Finds every taught object in a frame and grasps for it.

    Args:
        source: a library version view (``library.VersionView``: its ``number``, ``names()``,
            ``record_id()``, ``record()``) or a sequence of ``library.Record`` values (version 0).
        config: every tuning value.
        cache: models by record id, shared with earlier planners (a hot reload computes only
            the records that changed).
        ik_cache: IK verdicts shared with earlier planners.
    """

    def __init__(
        self,
        source,
        config: GrasperConfig = GrasperConfig(),
        *,
        cache: ModelCache | None = None,
        ik_cache: IKCache | None = None,
    ):
        self.config = config
        self.cache = cache if cache is not None else ModelCache(config.model.cache_size)
        self.models = load_models(source, config, self.cache)
        self.matcher = make_matcher(config.matching)
        c = config.choose
        self.ik_cache = ik_cache if ik_cache is not None else IKCache(c.ik_cache, c.ik_cache_m, c.ik_cache_deg)
        self.chooser = GraspChooser(c, self.ik_cache)

    @property
    def version(self) -> int:
        """The library version the planner matches against."""
        return self.models.version

    @property
    def names(self) -> list[str]:
        return sorted({m.name for m in self.models.models})

    def plan(self, frame, target: str | None = None) -> GraspResult:
        """Every library object found in ``frame`` (or only ``target``), each with its grasps best first.

        Returns:
            A :class:`~demograsp.protocol.GraspResult`: one entry per (object, grasp), the entries
            of one object consecutive and best first; objects with a reachable grasp first, then
            by score. An object whose every grasp is blocked still appears once (its best grasp),
            after the others, so its pose is reported.

        Raises:
            NotFoundError: ``target`` is not in the library version.
            FormatError, InputError: the frame's depth is unusable (NaN, negative, nothing usable).
        """
        t0 = time.perf_counter()
        allowed = None
        if target is not None:
            named = self.models.named(target)
            if not named:
                known = ", ".join(self.names[:20]) or "none"
                raise NotFoundError(f"target {target!r} is not in library version {self.version} (it holds: {known})")
            allowed = np.zeros(len(self.models.models), dtype=bool)
            allowed[named] = True
        scene = segment_scene(frame, self.config.scene)
        detections = []
        if scene.plane is not None and self.models.models:
            found = [
                localize(frame, scene, i, self.models, self.matcher, self.config, allowed)
                for i in range(len(scene.clusters))
            ]
            found = self._merged(frame, scene, found, allowed)
            detections = [d for d in found if d is not None and (target is None or d.model.name == target)]
        objects = self._grasps(frame, scene, detections)
        return GraspResult(
            frame_id=frame.frame_id,
            library_version=self.version,
            processing_time_s=time.perf_counter() - t0,
            objects=objects,
            camera_id=frame.camera_id,
        )

    def _merged(self, frame, scene, found: list, allowed) -> list:
        """Neighbouring clusters (closer than ``merge_gap_m``) that may be one object, tried again as one.

        An object the camera sees in two pieces is matched badly or not at all from either
        piece, or found twice, each piece then an obstacle to the other's grasps. Nearest
        pairs first, a pair is merged when a library object explains the union: for two
        pieces taken for the same object, when the render check accepts the union as it;
        for a piece and an unexplained neighbour, when it scores at least as well as the
        piece alone. The merged cluster replaces the two in ``scene``. Returns ``found`` for
        the clusters as they are then, one per cluster.
        """
        from scipy.spatial import cKDTree

        from grasper.scene import Cluster

        gap = self.config.scene.merge_gap_m
        if gap <= 0 or len(found) < 2:
            return found
        pairs = []
        for i in range(len(found)):
            tree = cKDTree(scene.clusters[i].points)
            for j in range(i + 1, len(found)):
                if found[i] is not None and found[j] is not None and found[i].model.name != found[j].model.name:
                    continue  # two objects
                d = float(tree.query(scene.clusters[j].points, distance_upper_bound=gap)[0].min())
                if d < gap:
                    pairs.append((d, i, j))
        used: set[int] = set()
        merged = []
        for _, i, j in sorted(pairs):
            if i in used or j in used:
                continue
            a, b = scene.clusters[i], scene.clusters[j]
            scene.clusters.append(Cluster(np.concatenate([a.points, b.points]), np.concatenate([a.pixels, b.pixels])))
            det = localize(frame, scene, len(scene.clusters) - 1, self.models, self.matcher, self.config, allowed)
            union = scene.clusters.pop()
            pieces = [found[k] for k in (i, j) if found[k] is not None]
            if det is None or any(p.model.name != det.model.name for p in pieces):
                continue
            if len(pieces) == 2 or det.score >= max((p.score for p in pieces), default=0.0):
                used |= {i, j}
                merged.append((union, det))
        if not merged:
            return found
        clusters, out = [], []
        for i, cluster in enumerate(scene.clusters):  # the clusters not merged, as they were
            if i not in used:
                out.append(None if found[i] is None else dataclasses.replace(found[i], cluster_index=len(clusters)))
                clusters.append(cluster)
        for union, det in merged:
            out.append(dataclasses.replace(det, cluster_index=len(clusters)))
            clusters.append(union)
        scene.clusters = clusters
        return out

    def _grasps(self, frame, scene, detections) -> list[FoundObject]:
        from scipy.spatial import cKDTree

        T_camera_base = np.linalg.inv(scene.T_base_camera)
        view = SceneView(scene.depth_m, frame.intrinsics, T_camera_base)
        with_grasps, blocked = [], []
        for det in sorted(detections, key=lambda d: -d.score):
            others = [c.points for k, c in enumerate(scene.clusters) if k != det.cluster_index]
            tree = cKDTree(np.concatenate(others)) if others else None
            chosen = self.chooser.choose(det, scene.plane, tree, view)
            if chosen:
                with_grasps.append((any(c.reachable for c in chosen), chosen, det))
            else:
                blocked.append(det)
        entries = []
        for _, chosen, det in sorted(with_grasps, key=lambda e: (not e[0], -e[2].score)):
            entries += [
                self._found(det, c.T_base_object, c.T_base_palm, c.opening_m, c.source, T_camera_base) for c in chosen
            ]
        for det in blocked:
            grasp = det.model.grasps[0]
            T = det.best.T_base_object
            entries.append(self._found(det, T, T @ grasp.T_object_palm, grasp.opening_m, grasp.source, T_camera_base))
        return entries

    def _found(self, det, T_base_object, T_base_palm, opening_m, source, T_camera_base) -> FoundObject:
        T_pre = T_base_palm.copy()
        T_pre[:3, 3] = T_base_palm[:3, 3] - self.config.choose.pregrasp_m * T_base_palm[:3, 2]
        return FoundObject(
            name=det.model.name,
            record_id=det.model.record_id,
            score=float(det.score),
            T_base_object=T_base_object,
            T_camera_object=T_camera_base @ T_base_object,
            T_base_palm=T_base_palm,
            T_base_pregrasp=T_pre,
            opening_m=float(opening_m),
            grasp_source=source,
        )
