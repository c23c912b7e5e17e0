"""Reading a demonstration folder: what the teacher accepts, and a clear error for what it does not."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from demograsp.camera import CameraIntrinsics
from demograsp.demo_folder import DemoFolderWriter
from demograsp.errors import FormatError, InputError, NotFoundError
from teacher.frames import load_frames

K = CameraIntrinsics.from_fov(32, 24, 58.0)


def _demo(tmp_path, frames: int = 3, masks: bool = False, depth_m: float = 0.5):
    rng = np.random.default_rng(0)
    out = tmp_path / "demo"
    with DemoFolderWriter(out, K, write_masks=masks) as w:
        for _ in range(frames):
            label = np.zeros((24, 32), np.uint8)
            label[8:16, 8:14], label[8:16, 14:20] = 1, 2
            w.add_frame(
                rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), np.full((24, 32), depth_m, np.float32), label
            )
        w.commit({"object_name": "cube"})
    return out


def test_reads_frames_and_never_the_ground_truth(tmp_path):
    demo = _demo(tmp_path, masks=True)
    frames = load_frames(demo)
    assert frames.color.shape == (3, 24, 32, 3) and frames.depth_mm.dtype == np.uint16
    assert int(frames.depth_mm[0, 0, 0]) == 500 and frames.masks is None and frames.meta["object_name"] == "cube"
    assert load_frames(demo, use_masks=True).masks[0, 10, 16] == 2
    # Damaging gt/ changes nothing: it is never read.
    (demo / "gt" / "frames.npz").write_bytes(b"garbage")
    for f in (demo / "gt" / "mask").iterdir():
        f.write_bytes(b"garbage")
    assert load_frames(demo).digest == frames.digest


def test_missing_folder_and_no_frames(tmp_path):
    with pytest.raises(NotFoundError, match="does not exist"):
        load_frames(tmp_path / "nope")
    demo = _demo(tmp_path)
    for sub in ("color", "depth"):
        for f in (demo / sub).iterdir():
            f.unlink()
    with pytest.raises(FormatError, match="no frames in color/"):
        load_frames(demo)


def test_unreadable_image(tmp_path):
    demo = _demo(tmp_path)
    (demo / "color" / "000001.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(FormatError, match="000001.png: not a readable PNG"):
        load_frames(demo)


def test_colour_and_depth_of_different_sizes_or_counts(tmp_path):
    demo = _demo(tmp_path)
    Image.fromarray(np.zeros((20, 30), np.uint16)).save(demo / "depth" / "000002.png")
    with pytest.raises(InputError, match="frame 000002: color 32x24 and depth 30x20 must both be 32x24"):
        load_frames(demo)
    (demo / "depth" / "000002.png").unlink()
    with pytest.raises(FormatError, match="same numbered frames"):
        load_frames(demo)


def test_depth_of_the_wrong_kind(tmp_path):
    demo = _demo(tmp_path)
    Image.fromarray(np.zeros((24, 32, 3), np.uint8)).save(demo / "depth" / "000000.png")
    with pytest.raises(InputError, match="16-bit single-channel PNG in millimetres"):
        load_frames(demo)


def test_missing_or_malformed_intrinsics(tmp_path):
    demo = _demo(tmp_path)
    (demo / "intrinsic.json").write_text("{not json")
    with pytest.raises(FormatError, match="intrinsic.json: not valid JSON"):
        load_frames(demo)
    (demo / "intrinsic.json").write_text(json.dumps({"width": 32, "height": 24, "intrinsic_matrix": [0] * 9}))
    with pytest.raises(FormatError, match="focal lengths must be positive"):
        load_frames(demo)
    (demo / "intrinsic.json").unlink()
    with pytest.raises(FormatError, match="no intrinsic.json"):
        load_frames(demo)


def test_depth_all_zero(tmp_path):
    with pytest.raises(InputError, match="every depth frame is all zero"):
        load_frames(_demo(tmp_path, depth_m=0.0))


def test_masks_asked_for_but_absent(tmp_path):
    with pytest.raises(InputError, match="--masks given but the folder has no mask/"):
        load_frames(_demo(tmp_path), use_masks=True)
