"""A second demonstration of a known object: one record, several grasps, in the stored frame."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from demograsp.hsr.hand_mapping import hsr_grasp_from_keypoints
from library.store import Library
from tests.teacher.hand_observations import record


def _record(out, obj, grasp, seed):
    return record(out, obj, grasp, seed, 48, write_masks=True)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("merge")
    return {
        "side": _record(root / "mug_side", "mug", "side", 11),
        "top": _record(root / "mug_top", "mug", "top", 12),
        "duck": _record(root / "duck", "duck", "side", 13),
    }


def _teach(demo, lib, name="mug", *flags):
    # --masks: these tests are about registering and merging, not about segmentation
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "teach",
            str(demo),
            "--name",
            name,
            "--library",
            str(lib),
            "--masks",
            "--json",
            "--quiet",
            *flags,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def mug_library(demos, tmp_path_factory):
    """A library with the mug taught from its side demonstration (once for this module: each
    test works on its own copy)."""
    lib = tmp_path_factory.mktemp("merge_lib") / "lib"
    first = _teach(demos["side"], lib)
    assert first.returncode == 0, first.stderr
    return lib


def _copy(lib, tmp_path):
    shutil.copytree(lib, tmp_path / "lib")
    return tmp_path / "lib"


def test_a_second_demonstration_adds_its_grasp_in_the_stored_frame(demos, mug_library, tmp_path):
    lib = _copy(mug_library, tmp_path)
    second = _teach(demos["top"], lib)
    assert second.returncode == 0, second.stderr
    summary = json.loads(second.stdout)
    assert summary["version"] == 2 and summary["joined_stored_record"]["fitness"] > 0.6
    with Library(lib) as library:
        record = library.checkout().record("mug")
        assert (
            library.checkout(1).record("mug").grasps[0].T_object_palm.tolist()
            == record.grasps[0].T_object_palm.tolist()
        )
    assert [g.kind for g in record.grasps] == ["side", "top"]
    # Where ground truth puts the second grasp in the stored frame (allowed in tests).
    gt1 = np.load(demos["side"] / "gt" / "frames.npz")
    gt2 = np.load(demos["top"] / "gt" / "frames.npz")
    T_urdf_stored = (
        np.linalg.inv(gt1["T_camera_object"][record.provenance["model_frame_index"]]) @ record.T_camera0_object
    )
    T_stored_urdf = np.linalg.inv(T_urdf_stored)
    truth = hsr_grasp_from_keypoints(gt2["keypoints_object"] @ T_stored_urdf[:3, :3].T + T_stored_urdf[:3, 3])
    ours = hsr_grasp_from_keypoints(record.grasps[1].hand.keypoints_m)
    assert np.linalg.norm(ours.grasp_point - truth.grasp_point) < 0.01
    assert np.degrees(np.arccos(np.clip(ours.approach @ truth.approach, -1, 1))) < 5


def test_a_demonstration_of_another_object_is_refused(demos, mug_library, tmp_path):
    # With completion on: the duck is registered to what the mug's demonstration saw, never to
    # the stored record's filled-in volume (on which another object's surface can lie).
    lib = _copy(mug_library, tmp_path)
    with Library(lib) as library:
        geometry = library.checkout().record("mug").geometry
    assert geometry.observed is not None and 0 < geometry.observed.sum() < len(geometry.observed)
    out = _teach(demos["duck"], lib, "mug")  # a duck taught under the mug's name
    assert out.returncode == 2 and "does not match the stored shape of 'mug'" in out.stderr, out.stderr
    with Library(lib) as library:
        assert library.head().number == 1 and len(library.checkout().record("mug").grasps) == 1
