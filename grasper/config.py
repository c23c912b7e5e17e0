"""The grasper's typed config: every tuning value of grasper/, in sections, in one place.

``demograsp config dump grasper`` prints the defaults; ``--config FILE`` (or
``$DEMOGRASP_CONFIG``) overrides any of them, e.g. a TOML file with ``[grasper.verify]
min_score = 0.6``. Each stage takes its section as an argument defaulting to the section's
defaults; :class:`~grasper.planner.GraspPlanner` holds one whole :class:`GrasperConfig`.
Lengths in metres, angles in degrees where the name says ``_deg``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from demograsp.config import Section
from demograsp.hsr.ik import IKConfig

__all__ = [
    "SceneConfig",
    "DescriptorConfig",
    "MatchingConfig",
    "RefineConfig",
    "VerifyConfig",
    "ModelConfig",
    "ChooseConfig",
    "ServiceConfig",
    "GrasperConfig",
    "grasper_ik_defaults",
]


class SceneConfig(Section):
    """Support plane and clusters (:mod:`grasper.scene`).

    Attributes:
        stride: use every n-th pixel in both directions (2: a quarter of a 640x480 frame).
        min_depth_m, max_depth_m: readings outside count as no reading.
        min_points: fewer valid readings than this and the frame is refused as unusable.
        floor_clearance_m: a plane this close to the base frame's z = 0 is the floor, not a support.
        plane_subsample: the plane is fitted on every n-th point.
        plane_bin_m: height histogram bin of the support-plane search.
        plane_band_m: points this close to the histogram peak seed the plane fit.
        plane_inlier_m: points this close to the fitted plane belong to it.
        max_tilt_deg: a support plane tilted more than this from horizontal is refused.
        min_plane_points: fewer plane inliers and there is no support (nothing is found).
        footprint_percentile: the table's x-y box is this percentile range of its inliers.
        footprint_margin_m: objects may overhang the table's box by this much.
        min_height_m, max_height_m: object points lie this high above the plane.
        cluster_voxel_m: voxel of the connected-component clustering.
        min_cluster_points: smaller clusters are noise.
        max_clusters: at most this many clusters (largest first) are examined.
        merge_gap_m: two clusters that come this close (nearest points), not both explained by
            a library object, are tried once more as one: an object the camera sees in two
            pieces (a drill's handle below its body, parted by its own shadow in depth). 0: never.
    """

    stride: int = Field(2, ge=1, le=16)
    min_depth_m: float = Field(0.1, gt=0)
    max_depth_m: float = Field(4.0, gt=0)
    min_points: int = Field(200, ge=10)
    floor_clearance_m: float = 0.1
    plane_subsample: int = Field(4, ge=1)
    plane_bin_m: float = Field(0.01, gt=0)
    plane_band_m: float = Field(0.02, gt=0)
    plane_inlier_m: float = Field(0.008, gt=0)
    max_tilt_deg: float = Field(15.0, gt=0, le=90)
    min_plane_points: int = Field(200, ge=3)
    footprint_percentile: float = Field(0.5, ge=0, lt=50)
    footprint_margin_m: float = Field(0.02, ge=0)
    min_height_m: float = Field(0.006, ge=0)
    max_height_m: float = Field(0.45, gt=0)
    cluster_voxel_m: float = Field(0.01, gt=0)
    min_cluster_points: int = Field(60, ge=3)
    max_clusters: int = Field(8, ge=1)
    merge_gap_m: float = Field(0.03, ge=0)


class DescriptorConfig(Section):
    """The global shortlist (:mod:`grasper.descriptors`).

    Attributes:
        shortlist: candidates per cluster passed on to local matching (the rest are never matched).
        views: directions each model is seen from at load time.
        facing: a point faces a view when its normal's cosine to the view direction exceeds this.
        view_cell_m, view_depth_m: the view's z-buffer cell, and how far behind the front a point still counts.
        size_weight: weight of the extent difference (per metre) against the histogram distance.
        colour_weight: weight of the chromaticity histogram distance (when both sides have colours).
        colour_bins: bins per chromaticity axis.
        min_brightness: darker colours (r+g+b below this) say little about hue and are left out.
    """

    shortlist: int = Field(3, ge=1)
    views: int = Field(24, ge=1)
    facing: float = Field(0.1, ge=-1, le=1)
    view_cell_m: float = Field(0.005, gt=0)
    view_depth_m: float = Field(0.01, gt=0)
    size_weight: float = Field(10.0, ge=0)
    colour_weight: float = Field(1.0, ge=0)
    colour_bins: int = Field(8, ge=2, le=64)
    min_brightness: float = Field(60.0, ge=0)


class MatchingConfig(Section):
    """Local features and robust matching (:mod:`grasper.matching`, chosen by name).

    Attributes:
        method: a name of ``grasper.matching.MATCHERS``.
        voxel_m: both clouds are downsampled to this before features are computed.
        normal_radius_m: radius of the normal estimate at that voxel.
        feature_radius_m: FPFH support radius.
        max_nn: neighbours of the FPFH and normal searches at most.
        distance_factor: RANSAC inlier distance in voxels.
        mutual_filter: keep only feature correspondences that are each other's nearest neighbour.
        edge_similarity: RANSAC's edge-length checker.
        max_iterations, confidence: RANSAC's stop criteria.
        hypotheses: pose hypotheses per model (independent RANSAC runs, or the best upright ones).
        neighbours: feature-space neighbours per scene point (upright matcher's correspondences).
        max_scene_points: the upright matcher draws its correspondences from at most this many scene points.
        upright_draws: correspondence pairs drawn by the upright RANSAC (all scored at once).
        upright_min_span_m: a pair closer than this across the up axis fixes no turn and is skipped.
        upright_rescore: the hypotheses with most correspondence inliers (per resting orientation)
            re-scored by how much of the scene lands on the model.
        upright_probe_points: scene points of that re-scoring.
        sweep_deg: when its features find no pose that verifies, each of the first ``sweep_models``
            is stood on the plane at the cluster in each resting orientation, turned about the
            plane's normal in steps of this many degrees, and refined from each (0: off). Features
            of a flat face are all alike, so a box seen mostly from one side can give no right
            correspondence at all.
        sweep_points: scene points of the coarse ICP that ranks those hypotheses.
        sweep_checks: of those, the ones the coarse ICP fitted best are refined and render-checked, this many.
        sweep_models: that many of the shortlist are swept, likeliest first, until one verifies
            (the right record is not always the likeliest: a banana among three other objects
            came second, and was found only when the second was swept too).
        sweep_early: sweep each of those models right after its features failed, before the next
            model's features are matched (else only once every shortlisted model failed). On the
            grasper benchmark's 140 scenes (seeds 100+ and 200+) it found the same objects, wrong
            identities and empty scenes as the late sweep: a quarter of the clusters are found by
            the sweep of the likeliest model, which no other model's features find.
        full_fallback: when no shortlisted model verifies standing upright, try the first one in any
            orientation (six-degree-of-freedom RANSAC).
        seed: random seed (Open3D's before each run, and the upright draws): reproducible poses.
    """

    method: str = "fpfh_upright"
    voxel_m: float = Field(0.006, gt=0)
    normal_radius_m: float = Field(0.015, gt=0)
    feature_radius_m: float = Field(0.03, gt=0)
    max_nn: int = Field(60, ge=5)
    distance_factor: float = Field(1.5, gt=0)
    mutual_filter: bool = False
    edge_similarity: float = Field(0.9, gt=0, lt=1)
    max_iterations: int = Field(20000, ge=10)
    confidence: float = Field(0.999, gt=0, lt=1)
    hypotheses: int = Field(2, ge=1)
    neighbours: int = Field(2, ge=1, le=8)
    max_scene_points: int = Field(300, ge=10)
    upright_draws: int = Field(1000, ge=10)
    upright_min_span_m: float = Field(0.02, ge=0)
    upright_rescore: int = Field(30, ge=1)
    upright_probe_points: int = Field(150, ge=10)
    sweep_deg: float = Field(20.0, ge=0, lt=360)
    sweep_points: int = Field(60, ge=10)
    sweep_checks: int = Field(8, ge=1)
    sweep_models: int = Field(2, ge=1)
    sweep_early: bool = True
    full_fallback: bool = True
    seed: int = 1


class RefineConfig(Section):
    """ICP refinement (:mod:`grasper.refine`).

    Attributes:
        distances_m: point-to-plane ICP runs with these correspondence distances, coarse to fine.
        iterations: ICP iterations per run at most.
        max_points: ICP uses at most this many scene points (evenly picked).
        converged_m: a step moving less than this (and turning less than ~0.006 deg) ends a run.
        symmetric_distances_m: the ICP runs of a symmetric pose (it starts close).
    """

    distances_m: tuple[float, ...] = (0.015, 0.006)
    iterations: int = Field(10, ge=1)
    max_points: int = Field(250, ge=10)
    converged_m: float = Field(3e-4, gt=0)
    symmetric_distances_m: tuple[float, ...] = (0.008,)


class VerifyConfig(Section):
    """The render check against the depth image (:mod:`grasper.verify`).

    The fit and score minimums (0.6, 0.45) are set from the verdicts of taught records on 99
    simulated scenes (single objects, four on the table, and objects never taught, among
    them a second can): right poses of records taught from a third of a turn scored
    0.45-0.6 (their completed sides poke a little into seen free space) and often explained
    only 75-90% of the cluster, while no hypothesis of a wrong object scored above 0.26.
    A record taken from an exact mesh needs coverage 0.9: it is what tells a yellow brick
    from a yellow duck of its size (fit 0.97, colour 0.98, coverage 0.83). A record fused
    from a demonstration needs 0.8: right poses of taught full records explained 80-88% of
    the cluster where the record has a hole or a side off by 1-2 cm (the banana's top, a
    cracker box's face where the fingers were), and 0.9 lost 18 of 130 cases of the grasper
    benchmark; what told a yellow duck from a taught banana there at 0.9 is told by the
    table now (``max_below_support``: the banana posed on the duck stood 8-25% in it).
    A record of a whole turn, completed (or from a mesh), needs score 0.58: once the teacher
    told its hand and object surface apart by colour, the taught lego explained the duck's
    cluster at 0.45-0.55 (coverage 0.90-0.97, fit 0.66-0.71, colour 0.66-0.83) in 4 of 5
    scenes without a duck in the library, while right poses of such records scored 0.60-0.99
    on the 139 entries of the grasper benchmark (the lowest: a soup can among neighbours).
    Such a record must also explain 0.78 of every cluster point (``min_coverage_all_full``):
    the taught duck explained a lego brick's cluster at score 0.65-0.75 (fit 0.96-0.99, coverage
    0.80-0.82 of what it could explain, 0.73-0.75 of all) in 3 of 5 scenes without a lego in
    the library; right poses of such records explained 0.81 or more of all on those 139.

    Attributes:
        stride: pixel step of the rendered check.
        depth_tolerance_m: a rendered and a measured depth this close agree (plus ``depth_tolerance_rel`` x depth).
        depth_tolerance_rel: the part of the tolerance growing with depth (sensor noise).
        explained_m: a cluster point this close to the posed model is explained by it.
        probe_points: cluster points (evenly picked) checked for being explained, and for colour.
        min_fit: the posed model may leave at most 1 - this of its visible pixels in seen free space.
        min_coverage: at least this fraction of the cluster must be explained, of the points
            the record could explain: a point whose surface faces a way the record's
            demonstration never saw (no observed normal within ``unseen_deg``) is left out
            when it is not explained. A record taught from a third of a turn then is not
            refused for the sides it never saw, while what it did see must match.
        completed_weight: in ``fit``, a pixel showing completed (unseen) record surface counts this
            much of one showing seen surface.
        min_coverage_all: and at least this fraction of every cluster point, left-out ones
            included, for a partial or short record.
        min_coverage_all_full: the same for any other record (a whole turn, completed; or a mesh).
        unseen_deg: a scene normal this far from every seen direction of the record faces an unseen way.
        min_coverage_partial: the same for a record that holds only the surface its
            demonstration saw (taught without shape completion: where the fingers were, it
            has a hole, so part of the real object is left unexplained).
        min_coverage_short: the same for a record taught from a short demonstration (one that
            turned the object less than ``short_turn_deg``: most of its shape is completed, and
            the completion is a guess).
        min_coverage_fused: the same for any other record whose shape was fused from a
            demonstration (``ObjectModel.fused``); a record from a mesh keeps ``min_coverage``.
        short_turn_deg: a demonstration that turned the object less than this is short.
        short_frames: and so is a record fused from fewer frames than this: the demo's lego,
            turned 363 degrees in 120 frames of which 66 were fused, scored 0.51-0.65 at right
            poses (fit 0.63-0.76), under ``min_score_full``.
        chroma_tolerance: a seen and a stored colour agree when their chromaticities (r, g over
            r+g+b) are this close.
        min_brightness: darker colours (r+g+b) say little about hue and are not compared.
        min_colour_points: fewer comparable colours and colour is not judged (counts as agreeing).
        min_colour: at least this fraction of the compared colours must agree.
        min_score: fit x coverage x colour of an accepted pose of a partial or short record.
        min_score_full: the same for any other record (a whole turn, completed; or a mesh).
        equal_score: hypotheses within this of the best score "explain the data about equally".
        confident_score: a hypothesis explaining a cluster this well ends the search down its
            model's other hypotheses.
        decisive_score: a model with a pose accepted at this score or more ends the search down
            the cluster's shortlist (the models after it are not tried). On the 261 clusters of
            the grasper benchmark's 140 scenes (seeds 100+ and 200+, the ten taught records), no
            model but the one that won had an accepted pose scoring over 0.46 (the taught duck
            on a lego brick, which the lego won at 0.63); the winners' median was 0.78.
        symmetric_margin: a symmetric pose scoring this much below the best before its ICP is dropped.
        distinct_m, distinct_deg: poses closer than this (position and turn) are one pose.
        support_tolerance_m: a model point this far below the table top is in the table.
        max_below_support: at most this fraction of the posed model may be in the table.
        support_band_m: a posed model's points this close to the table top (to its lowest
            point, when that is above the top) are what it rests on.
        min_balance_m: an object standing alone must have its centre, seen from above, at
            least this far inside the outline of what it rests on, or it would topple: the
            taught duck posed on a lego brick's cluster had its centre 1-3.4 mm outside (and
            explained 82-88% of the cluster at fit 0.93-0.99: coverage no longer told them
            apart once the duck was taught well), the right poses of 60 single-object scenes
            9.6 mm or more inside. A duck taught again stood upright there (7.9-8.8 mm inside):
            this check does not tell the two apart in general.
        lean_gap_m: a cluster with another this close may lean on it: its balance is not judged.
        unseen_max_m: an unexplained point facing an unseen way is left out of ``coverage``
            only within this distance of the posed model (0: at any distance), unless the
            record is partial (no completion: its unseen sides are not there at all). Shape
            completion put a guess of the sides the demonstration missed; a point
            farther off is not this object's (a lego brick's surface beyond a taught duck
            posed in its place was left out as "unseen" and the duck accepted: 5 of the
            grasper benchmark's 100 scenes without a taught object, 1 with 2 cm).
    """

    stride: int = Field(2, ge=1, le=16)
    depth_tolerance_m: float = Field(0.008, gt=0)
    depth_tolerance_rel: float = Field(0.01, ge=0)
    explained_m: float = Field(0.008, gt=0)
    probe_points: int = Field(400, ge=10)
    min_fit: float = Field(0.6, ge=0, le=1)
    min_coverage: float = Field(0.9, ge=0, le=1)
    min_coverage_fused: float = Field(0.8, ge=0, le=1)
    min_coverage_all: float = Field(0.6, ge=0, le=1)
    min_coverage_all_full: float = Field(0.78, ge=0, le=1)
    completed_weight: float = Field(0.5, ge=0, le=1)
    unseen_deg: float = Field(35.0, ge=0, le=180)
    min_coverage_partial: float = Field(0.75, ge=0, le=1)
    min_coverage_short: float = Field(0.75, ge=0, le=1)
    short_turn_deg: float = Field(150.0, ge=0, le=3600)
    short_frames: int = Field(100, ge=0)
    chroma_tolerance: float = Field(0.05, gt=0)
    min_brightness: float = Field(60.0, ge=0)
    min_colour_points: int = Field(20, ge=1)
    min_colour: float = Field(0.5, ge=0, le=1)
    min_score: float = Field(0.45, ge=0, le=1)
    min_score_full: float = Field(0.58, ge=0, le=1)
    equal_score: float = Field(0.05, ge=0, le=1)
    confident_score: float = Field(0.92, ge=0, le=1)
    decisive_score: float = Field(0.6, ge=0, le=1)
    symmetric_margin: float = Field(0.2, ge=0, le=1)
    distinct_m: float = Field(0.01, ge=0)
    distinct_deg: float = Field(10.0, ge=0)
    support_tolerance_m: float = Field(0.01, ge=0)
    max_below_support: float = Field(0.05, ge=0, le=1)
    support_band_m: float = Field(0.005, gt=0)
    min_balance_m: float = Field(0.003)
    lean_gap_m: float = Field(0.02, ge=0)
    unseen_max_m: float = Field(0.02, ge=0)


class ModelConfig(Section):
    """What is computed from a record's geometry when a version is loaded (:mod:`grasper.models`).

    Attributes:
        dense_voxel_m: the model cloud of ICP, verification and grasp checks.
        max_dense_points: at most this many points in it.
        symmetry_steps: turns tried about a continuous symmetry axis.
        flips: also try quarter, half and three-quarter turns about the object frame's axes (the
            two ends of a bottle, the faces of a box) and half turns about other principal axes.
        resting_orientations: resting orientations tried by the upright matcher (+z first, then stable poses).
        resting_min_probability: a stable pose less likely than this (by its hull) is not tried.
        resting_distinct_deg: stable poses closer than this to one already kept are the same.
        seen_direction_deg: grid step of the record's seen surface directions (``ObjectModel.seen_directions``).
        seen_min_share: a grid cell holding fewer of the observed points' normals than this share is not seen.
        cache_size: feature sets kept by record id (across versions).
    """

    dense_voxel_m: float = Field(0.003, gt=0)
    max_dense_points: int = Field(6000, ge=100)
    symmetry_steps: int = Field(8, ge=1)
    flips: bool = True
    resting_orientations: int = Field(3, ge=1)
    resting_min_probability: float = Field(0.15, ge=0, le=1)
    resting_distinct_deg: float = Field(20.0, ge=0)
    seen_direction_deg: float = Field(5.0, gt=0, le=90)
    seen_min_share: float = Field(0.002, ge=0, le=1)
    cache_size: int = Field(512, ge=1)


def grasper_ik_defaults() -> IKConfig:
    """The whole-body IK the grasper ranks with: the robot's own kinematics in closed form (a ranking, not a plan).

    At most 8 distinct solutions are tried against the scene.
    """
    return IKConfig(method="closed_form", max_restarts=8)


class ChooseConfig(Section):
    """Grasp ranking by what the robot can do (:mod:`grasper.choose`).

    Attributes:
        pregrasp_m: the pre-grasp is this far back along the palm's z (approach) axis.
        table_clearance_m: the palm's and the proximal finger links' boxes (the robot's own
            shapes, :func:`demograsp.hsr.gripper.gripper_link_boxes`) stay this far above the
            support plane.
        pad_table_touch_m: the distal (pad) links' boxes may reach this far below the
            support plane as the grasper sees it (the simulator lets the pads touch the table
            3 mm deep; the rest is left for the plane's error).
        path_step_m: the table is checked at this spacing along the way from pre-grasp to grasp.
        other_clearance_m: no point of another cluster comes closer than this to the gripper.
        own_penetration_points: at most this many of the object's own model points inside the palm or a finger.
        flip_palm: also offer each grasp turned half about the approach axis (the gripper is symmetric).
        posture_weight: score given up per radian the wrist must wind from the nearest usual posture.
        max_approach_up_deg: a grasp whose approach climbs more than this above the horizontal
            is not offered (the arm would come from under the object, through the table).
        tilts_deg: each grasp is also offered turned by these angles about its closing axis
            (through the fingertips or the object's centre: ``tilt_about_centre_m``; the
            approach tilts).
        tilt_weight: score given up per radian of such a turn.
        tilt_about_centre_m: a grasp that encloses the object's centre (within this of its
            approach axis across the fingers) is tilted about that centre, others about the
            fingertips (0: always the fingertips).
        spins_deg: when no candidate is reachable, each grasp is also offered turned this much
            about its approach axis (the closing direction turns; the centring then finds
            the opening); empty: never.
        spin_weight: score given up per radian of such a turn.
        centre_fingers: slide each grasp along its closing axis so the fingers sit evenly about
            the stored shape's cross-section between them, and widen the opening when that
            cross-section needs it (a person's pinch is rarely centred; a parallel gripper's is).
        centre_margin_m: the opening is at least the cross-section's width plus this.
        square_deg: before centring, each grasp is turned through its pinch point about the
            axes of ``square_axes`` by up to this much (in ``square_step_deg`` steps) to where the
            stored shape's section between the fingers is narrowest: a pinch squared up
            to the faces it closes on (a hand fitted from a partial demonstration is often
            some 20 degrees off, and a slanted pinch slips). 0 turns nothing.
        square_step_deg: the step of those turns.
        square_axes: which turns are tried: ``"fingers"`` (about the palm's x, across the
            fingers: the approach and the closing line tilt together) and ``"approach"``
            (about z). Only the first by default: on records with hand surface left in
            them (the soup can's), turning about the approach made the grasps worse.
        square_slack_m: a turn is taken only when it narrows the section by more than this per
            10 degrees (a round section is as wide every way: the person's grasp stays).
        engage_m: the fingertips reach at least this far past the nearest depth at which the
            stored section between the fingers is (nearly: ``engage_width``) at its widest; a
            grasp whose tips stop short is slid forward along its approach, up to
            ``deepen_max_m``, when the slid one is clear (fingers closing on a can's near side
            squeeze it out of the hand). None: never.
        engage_width: the share of the widest section that counts as widest.
        deepen_max_m: the longest such slide.
        deepen_bin_m: the depth steps in which the section's width is measured.
        toward_centre_max_m: each grasp is slid along the axis across its fingers (the palm's
            x) towards the stored shape's centroid by up to this much (or half of it) when the
            section between the fingers there fits the gripper and the slid grasp is clear
            (a pinch near an object's end lets it turn out of the HSR's narrow pads). 0: never.
        toward_centre_min_m: a centroid closer than this along that axis moves nothing.
        seen_through_fraction: a candidate is dropped when the camera saw through at least this
            fraction of the stored surface between its fingers (the points of that section facing
            the camera, posed, against the frame's depth: the sensor read farther than the point
            by more than ``seen_through_m`` plus ``seen_through_rel`` of its depth): the fingers
            would close on surface the record holds and the scene does not, most often the
            demonstrator's hand left in the record where the person held it. None: never.
        seen_through_min_points: fewer compared points than this say nothing (the section is
            hidden from the camera, or outside its image).
        seen_through_m, seen_through_rel: the depth tolerance of that comparison.
        max_per_object: at most this many grasps per object in a result.
        same_m, same_deg: a candidate this close to a better one (palm position and turn) repeats it.
        ik_checks: whole-body IK runs per object at most (best candidates first).
        ik_successes: stop checking an object after this many reachable grasps.
        ik_cache: IK verdicts kept by (quantised) palm pose, across frames.
        ik_cache_m, ik_cache_deg: quantisation of that key.
        arm_clearance_m: in the IK collision check, points on the arm's shapes (the robot's own
            :mod:`demograsp.hsr.geometry`) stay this far above the table and from other clusters.
        arm_points_m: spacing of those points.
        ik: the whole-body IK settings.
    """

    pregrasp_m: float = Field(0.1, ge=0)
    table_clearance_m: float = Field(0.003, ge=0)
    pad_table_touch_m: float = Field(0.001, ge=0)
    path_step_m: float = Field(0.01, gt=0)
    other_clearance_m: float = Field(0.01, ge=0)
    own_penetration_points: int = Field(3, ge=0)
    flip_palm: bool = True
    posture_weight: float = Field(0.05, ge=0)
    max_approach_up_deg: float = Field(10.0, ge=-90, le=90)
    tilts_deg: tuple[float, ...] = (0.0,) + tuple(s * a for a in range(15, 121, 15) for s in (-1.0, 1.0))
    tilt_weight: float = Field(0.3, ge=0)
    tilt_about_centre_m: float = Field(0.02, ge=0)
    spins_deg: tuple[float, ...] = tuple(s * a for a in (15.0, 30.0, 45.0, 60.0, 90.0) for s in (-1.0, 1.0))
    spin_weight: float = Field(0.3, ge=0)
    centre_fingers: bool = True
    centre_margin_m: float = Field(0.01, ge=0)
    square_deg: float = Field(30.0, ge=0, le=90)
    square_step_deg: float = Field(7.5, gt=0)
    square_slack_m: float = Field(0.001, ge=0)
    square_axes: tuple[Literal["approach", "fingers"], ...] = ("fingers",)
    engage_m: float | None = Field(0.015, ge=0)
    engage_width: float = Field(0.95, gt=0, le=1)
    deepen_max_m: float = Field(0.04, ge=0)
    deepen_bin_m: float = Field(0.005, gt=0)
    toward_centre_max_m: float = Field(0.03, ge=0)
    toward_centre_min_m: float = Field(0.005, ge=0)
    seen_through_fraction: float | None = Field(0.5, gt=0, le=1)
    seen_through_min_points: int = Field(10, ge=1)
    seen_through_m: float = Field(0.008, ge=0)
    seen_through_rel: float = Field(0.01, ge=0)
    max_per_object: int = Field(6, ge=1)
    same_m: float = Field(0.01, ge=0)
    same_deg: float = Field(10.0, ge=0)
    ik_checks: int = Field(12, ge=0)
    ik_successes: int = Field(2, ge=1)
    ik_cache: int = Field(4096, ge=0)
    ik_cache_m: float = Field(0.01, gt=0)
    ik_cache_deg: float = Field(5.0, gt=0)
    arm_clearance_m: float = Field(0.01, ge=0)
    arm_points_m: float = Field(0.02, gt=0)
    ik: IKConfig = Field(default_factory=grasper_ik_defaults)


class ServiceConfig(Section):
    """``demograsp grasper serve`` (:mod:`grasper.service`).

    Attributes:
        library_poll_s: how often a local library folder is checked for a new version.
        library_timeout_s: how long to wait for the library service's answers.
        library_resync_s: while following a served library, how often to ask for its head.
        idle_poll_s: the worker's wait for a new frame before it looks at the stop flag.
    """

    library_poll_s: float = Field(1.0, gt=0)
    library_timeout_s: float = Field(10.0, gt=0)
    library_resync_s: float = Field(2.0, gt=0)
    idle_poll_s: float = Field(0.1, gt=0)


class GrasperConfig(Section):
    """Every section of the grasper's config."""

    scene: SceneConfig = SceneConfig()
    descriptor: DescriptorConfig = DescriptorConfig()
    matching: MatchingConfig = MatchingConfig()
    refine: RefineConfig = RefineConfig()
    verify: VerifyConfig = VerifyConfig()
    model: ModelConfig = ModelConfig()
    choose: ChooseConfig = ChooseConfig()
    service: ServiceConfig = ServiceConfig()

    @model_validator(mode="after")
    def _depth_range(self):
        if self.scene.min_depth_m >= self.scene.max_depth_m:
            raise ValueError("scene.min_depth_m must be below scene.max_depth_m")
        return self
