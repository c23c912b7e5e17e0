"""GraspPlanner on seeded sim frames with true-mesh records (unit tests: never a benchmark figure).

Accuracy is ADD-S against the simulator's true pose (allowed in tests): below 10% of the
object's diameter, with the right identity, alone and with all four built-ins on the table.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from demograsp.errors import FormatError, InputError, NotFoundError
from demograsp.hsr.gripper import MAX_OPENING_M, fingertip_depth
from demograsp.protocol import GraspResult, SceneFrame
from grasper.metrics import add_s, diameter
from tests.grasper.conftest import BUILTINS


def _best(result: GraspResult) -> dict:
    """The first (best) entry of each object in a result, by name."""
    out = {}
    for o in result.objects:
        out.setdefault(o.name, o)
    return out


def _check_accuracy(result, shot, records, names):
    best = _best(result)
    assert set(best) == set(names), f"found {sorted(best)}, expected {sorted(names)}"
    for name in names:
        points = np.asarray(records[name].geometry.points_m, dtype=float)
        error = add_s(points, best[name].T_base_object, shot.truth[name])
        assert error < 0.1 * diameter(points), f"{name}: ADD-S {1000 * error:.1f} mm"


@pytest.fixture(scope="module")
def planner(planner_factory):
    return planner_factory()


@pytest.mark.parametrize("name", ["mug", "lego"])
def test_one_object_alone_is_found_with_its_pose(planner, shots, records, name):
    result = planner.plan(shots[name].frame)
    _check_accuracy(result, shots[name], records, [name])
    assert result.frame_id == shots[name].frame.frame_id and result.library_version == 0


def test_all_four_on_the_table_are_found_with_their_poses(planner, shots, records):
    result = planner.plan(shots["all"].frame)
    _check_accuracy(result, shots["all"], records, BUILTINS)
    # the entries of one object are consecutive (best grasp first)
    order = [o.name for o in result.objects]
    assert [n for i, n in enumerate(order) if i == 0 or order[i - 1] != n] == list(dict.fromkeys(order))


def test_grasps_are_stored_grasps_carried_into_the_scene(planner, shots, records):
    result = planner.plan(shots["mug"].frame)
    kinds = {f"{g.kind}#{i}" for i, g in enumerate(records["mug"].grasps)}
    for o in result.objects:
        # "side#0", "side#0 tilt-15" (turned about the closing axis), "... square+7.5" (then about the fingers')
        source = o.grasp_source.split(" ")[0]
        tilt = " tilt" in o.grasp_source
        square = re.search(r" square([+-][0-9.]+)", o.grasp_source)
        turn = np.radians(float(square.group(1))) if square else 0.0
        assert source in kinds
        assert 0 < o.opening_m <= MAX_OPENING_M
        back = o.T_base_palm[:3, 3] - o.T_base_pregrasp[:3, 3]
        assert np.allclose(back, 0.1 * o.T_base_palm[:3, 2], atol=1e-9)  # 0.1 m back along the approach axis
        assert np.allclose(o.T_camera_object, np.linalg.inv(shots["mug"].frame.T_base_camera) @ o.T_base_object)
        # the palm's pose relative to the object is one of the record's grasps (possibly turned half
        # about z); a tilted one keeps the closing axis and the pinch point, a squared one turns the
        # closing axis by its turn about the pinch point; the pinch point may then slide along the
        # closing axis (the fingers centred on the object's section between them), and along the
        # approach and across the fingers as its label says
        T_object_palm = np.linalg.inv(o.T_base_object) @ o.T_base_palm
        stored = records["mug"].grasps[int(source.split("#")[1])]
        depth = fingertip_depth(stored.opening_m)
        closing = stored.T_object_palm[:3, 1]
        pinch = T_object_palm[:3, 3] + depth * T_object_palm[:3, 2]
        slide = pinch - (stored.T_object_palm[:3, 3] + depth * stored.T_object_palm[:3, 2])
        closing_now = T_object_palm[:3, 1]
        # "... deeper12mm" (slid along the approach), "... along-17mm" (across the fingers): labels in mm
        deeper = re.search(r" deeper([0-9]+)mm", o.grasp_source)
        along = re.search(r" along([+-][0-9]+)mm", o.grasp_source)
        moved = (float(deeper.group(1)) / 1000 if deeper else 0.0) * T_object_palm[:3, 2]
        moved = moved + (float(along.group(1)) / 1000 if along else 0.0) * T_object_palm[:3, 0]
        slide = slide - moved
        atol = 1e-3 if deeper or along else 1e-6  # the labels' rounding
        assert np.allclose(slide, (slide @ closing_now) * closing_now, atol=atol)
        assert abs(slide @ closing_now) < MAX_OPENING_M / 2
        assert abs(abs(closing_now @ closing) - np.cos(turn)) < 1e-6
        assert o.opening_m >= stored.opening_m - 1e-9
        if not tilt and not square and not deeper and not along:
            assert np.allclose(np.cross(T_object_palm[:3, 3] - stored.T_object_palm[:3, 3], closing), 0, atol=1e-6)
    assert result.objects, "the mug has at least one grasp"


def test_a_scene_without_taught_objects_gives_an_empty_list(planner_factory, shots):
    planner = planner_factory(["block", "duck"])
    for name in ("mug", "lego"):
        assert planner.plan(shots[name].frame).objects == []


def test_target_restricts_the_answer_to_that_object(planner, shots):
    result = planner.plan(shots["all"].frame, target="duck")
    assert result.objects and {o.name for o in result.objects} == {"duck"}
    with pytest.raises(NotFoundError, match="teapot.*not in library version"):
        planner.plan(shots["all"].frame, target="teapot")


def _with_depth(frame: SceneFrame, depth: np.ndarray) -> SceneFrame:
    return SceneFrame(frame.frame_id, frame.camera_id, frame.rgb, depth, frame.intrinsics, frame.T_base_camera)


def test_unusable_depth_is_refused(planner, shots):
    frame = shots["mug"].frame
    nan = frame.depth.copy()
    nan[10, 10] = np.nan
    with pytest.raises(FormatError, match="NaN or infinite"):
        planner.plan(_with_depth(frame, nan))
    with pytest.raises(FormatError, match="negative"):
        planner.plan(_with_depth(frame, -np.abs(frame.depth)))
    with pytest.raises(InputError, match="usable depth readings"):
        planner.plan(_with_depth(frame, np.zeros_like(frame.depth)))


def test_a_frame_without_a_table_finds_nothing(planner, shots):
    frame = shots["mug"].frame
    wall = np.full_like(frame.depth, 0.0)
    wall[:, :] = 2.0  # a flat wall straight ahead: no horizontal support
    result = planner.plan(_with_depth(frame, wall.astype(np.float32)))
    assert result.objects == []


def _split(frame: SceneFrame, config, band_m: float) -> SceneFrame:
    """The frame with no readings where its one object is within ``band_m / 2`` of its middle height:
    the object in two pieces about ``band_m`` apart, as a camera sees one parted by its own shadow."""
    from grasper.scene import segment_scene

    (cluster,) = segment_scene(frame, config).clusters
    z = cluster.points[:, 2]
    depth = frame.depth.copy()
    s = config.stride
    for u, v in cluster.pixels[np.abs(z - np.median(z)) < band_m / 2]:
        depth[v - s : v + s + 1, u - s : u + s + 1] = 0.0
    return _with_depth(frame, depth)


def test_an_object_seen_in_two_pieces_is_found_once_as_one(planner_factory, shots, records):
    """Each piece of a mug parted 2.5 cm by a band of no readings passes for a mug, so without
    merging the mug is found twice, each piece an obstacle to the other's grasps; merged, it
    is one mug in its pose."""
    from grasper.scene import segment_scene

    planner = planner_factory()
    shot = shots["mug"]
    frame = _split(shot.frame, planner.config.scene, 0.015)
    assert len(segment_scene(frame, planner.config.scene).clusters) == 2  # the split is real
    result = planner.plan(frame)
    _check_accuracy(result, shot, records, ["mug"])
    assert len({o.score for o in result.objects}) == 1  # one detection (each has its render-check score)
    unmerged = planner_factory(overrides={"scene": {"merge_gap_m": 0.0}}).plan(frame)
    assert len({o.score for o in unmerged.objects if o.name == "mug"}) == 2
