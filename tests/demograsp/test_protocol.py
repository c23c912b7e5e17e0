"""Wire messages round-trip and malformed bytes are refused with a clear FormatError."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from demograsp.camera import CameraIntrinsics
from demograsp.errors import FormatError, InputError, NotBuiltError, NotFoundError, UnreachableError
from demograsp.protocol import (
    ErrorReport,
    FoundObject,
    GraspCommand,
    GraspOutcome,
    GraspResult,
    SceneFrame,
    decode,
    encode,
)
from demograsp.protocol.messages import kind_of


def _frame(depth_unit="m") -> SceneFrame:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
    depth = (
        rng.uniform(0.5, 2, (6, 8)).astype(np.float32)
        if depth_unit == "m"
        else rng.integers(500, 2000, (6, 8)).astype(np.uint16)
    )
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.02, 1.1]
    return SceneFrame(
        7,
        "head",
        rgb,
        depth,
        CameraIntrinsics(rgb.shape[1], rgb.shape[0], 520.0, 521.0, 3.5, 2.5),
        T,
        depth_unit=depth_unit,
    )


@pytest.mark.parametrize("unit", ["m", "mm"])
def test_scene_frame_round_trip(unit):
    f = _frame(unit)
    g = SceneFrame.from_bytes(f.to_bytes())
    assert (g.frame_id, g.camera_id, g.depth_unit) == (7, "head", unit)
    np.testing.assert_array_equal(g.rgb, f.rgb)
    np.testing.assert_array_equal(g.depth, f.depth)
    np.testing.assert_allclose(g.T_base_camera, f.T_base_camera)
    np.testing.assert_allclose(g.depth_m(), f.depth_m(), atol=1e-6)


def test_grasp_messages_round_trip():
    T = np.eye(4)
    obj = FoundObject("mug", "ab12", 0.9, T, T, T, T, 0.08, "side#0")
    res = GraspResult.from_bytes(GraspResult(3, 5, 0.12, [obj], "head").to_bytes())
    assert res.objects[0].name == "mug" and res.library_version == 5
    cmd = GraspCommand.from_bytes(GraspCommand("mug", [T, T], [0.05, 0.06], 9).to_bytes())
    assert len(cmd.T_base_palm) == 2 and cmd.opening_m == [0.05, 0.06] and cmd.command_id == 9
    out = GraspOutcome.from_bytes(GraspOutcome(9, True, "success", 2, {"plan": 0.1}).to_bytes())
    assert out.success and out.planning_attempts == 2
    err = ErrorReport.from_bytes(ErrorReport("sim", "x", "y").to_bytes())
    assert (err.process, err.what, err.why) == ("sim", "x", "y")


def _with_header(header: dict, body: bytes = b"") -> bytes:
    raw = json.dumps(header).encode()
    return b"DGM1" + struct.pack("<I", len(raw)) + raw + body


@pytest.mark.parametrize(
    "data, match",
    [
        (b"", "bad magic"),
        (b"\x80\x04pickle", "bad magic"),
        (b"DGM1" + struct.pack("<I", 10**9), "header length"),
        (b"DGM1" + struct.pack("<I", 3) + b"{{{", "not valid JSON"),
        (_with_header({"schema": 99, "type": "scene_frame", "fields": {}}), "schema version 99"),
        (
            _with_header(
                {
                    "schema": 1,
                    "type": "scene_frame",
                    "fields": {},
                    "arrays": [{"name": "rgb", "dtype": "object", "shape": [1], "offset": 0, "nbytes": 8}],
                }
            ),
            "not allowed",
        ),
        (
            _with_header(
                {
                    "schema": 1,
                    "type": "scene_frame",
                    "fields": {},
                    "arrays": [{"name": "rgb", "dtype": "uint8", "shape": [100], "offset": 0, "nbytes": 100}],
                },
                b"x" * 10,
            ),
            "out of bounds",
        ),
        (_with_header({"schema": 1, "type": "grasp_result", "fields": {}}), "expected a 'scene_frame'"),
        (b"DGM1" + struct.pack("<I", 200000) + b"[" * 100000 + b"]" * 100000, "nested too deeply"),
    ],
)
def test_malformed_bytes_are_refused(data, match):
    with pytest.raises(FormatError, match=match):
        SceneFrame.from_bytes(data)


def test_well_formed_edge_cases_still_decode():
    """The checks of docs/protocol.md refuse nothing legal: empty arrays, 64-bit integers, big floats."""
    _, _, arrays = decode(
        _with_header(
            {
                "schema": 1,
                "type": "t",
                "fields": {},
                "arrays": [{"name": "a", "dtype": "float64", "shape": [0, 7], "offset": 0, "nbytes": 0}],
            }
        )
    )
    assert arrays["a"].shape == (0, 7)
    _, fields, arrays = decode(_with_header({"schema": 1, "type": "t", "fields": {"big": 2**63 - 1, "x": 1e300}}))
    assert fields == {"big": 2**63 - 1, "x": 1e300} and arrays == {}


def test_scene_frame_field_checks():
    f = _frame()
    bad_pose = f.to_bytes().replace(b'"T_base_camera":[1.0', b'"T_base_camera":[7.0')
    with pytest.raises(FormatError, match="orthonormal"):
        SceneFrame.from_bytes(bad_pose)
    _, fields, arrays = decode(f.to_bytes())
    fields["width"] = 9
    with pytest.raises(FormatError, match="'rgb' must be uint8 of shape"):
        SceneFrame.from_bytes(encode("scene_frame", fields, dict(arrays)))
    fields["width"] = 8
    del fields["fx"]
    with pytest.raises(FormatError, match="missing field 'fx'"):
        SceneFrame.from_bytes(encode("scene_frame", fields, dict(arrays)))


def test_size_limit_checked_before_decoding():
    with pytest.raises(FormatError, match="exceeds the limit"):
        decode(b"DGM1" + b"\0" * 100, max_bytes=50)


def test_grasp_command_limits():
    with pytest.raises(FormatError, match="one opening each"):
        GraspCommand.from_bytes(GraspCommand("mug", [np.eye(4)], [0.05, 0.06]).to_bytes())


@pytest.mark.parametrize(
    "exc, kind",
    [
        (InputError("bad flag"), "input"),
        (NotFoundError("no mug"), "not_found"),
        (FormatError("damaged"), "format"),
        (UnreachableError("too far"), "input"),
        (NotBuiltError("later"), "not_found"),
        (TimeoutError("locked"), "busy"),
        (KeyError("x"), "internal"),
        (ZeroDivisionError(), "internal"),
    ],
)
def test_error_reports_carry_a_kind_derived_from_the_exception(exc, kind):
    assert kind_of(exc) == kind
    report = ErrorReport.from_bytes(ErrorReport.from_exception("library", "records/mug", exc).to_bytes())
    assert report.kind == kind and report.process == "library" and report.what == "records/mug"
    assert ("internal error (" in report.why) == (kind == "internal")


def test_error_kind_of_a_class_that_names_it():
    class Busy(Exception):
        error_kind = "busy"

    assert kind_of(Busy()) == "busy" and ErrorReport.from_exception("p", "w", Busy("held")).kind == "busy"


def test_error_report_kind_decoding_is_backward_and_forward_compatible():
    old = encode("error", {"process": "sim", "what": "x", "why": "InputError: y", "timestamp": 1.0})
    assert ErrorReport.from_bytes(old).kind == "internal"  # older peers named no kind
    newer = encode("error", {"process": "sim", "what": "x", "why": "y", "timestamp": 1.0, "kind": "quota"})
    assert ErrorReport.from_bytes(newer).kind == "internal"  # a kind added later
    with pytest.raises(FormatError, match="'kind' must be str"):
        ErrorReport.from_bytes(encode("error", {"process": "s", "what": "x", "why": "y", "timestamp": 1.0, "kind": 3}))
    assert ErrorReport("sim", "x", "y").kind == "input"  # built directly: a rejected input
    with pytest.raises(ValueError, match="not one of"):
        ErrorReport("sim", "x", "y", kind="oops")
