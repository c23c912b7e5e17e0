"""The demonstration folder on disk (SPEC "Demonstration folder"): writer and reader.

Layout (named path templates below)::

    DEMO_DIR/
      intrinsic.json        Open3D PinholeCameraIntrinsic layout
      color/000000.png      8-bit RGB
      depth/000000.png      16-bit, millimetres, 0 = no reading
      mask/000000.png       optional: 0 background, 1 hand, 2 object
      meta.json             optional: format, object name, camera, notes, ...
      gt/                   simulation ground truth, for evaluation only
        info.json           names, frames and units of the arrays
        frames.npz          per-frame arrays (no pickled objects)
        mask/000000.png     ground-truth masks 0/1/2

The writer's lifecycle is create / add_frame / write_gt / commit: everything goes into
``DEMO_DIR.partial`` and is renamed into place by :meth:`DemoFolderWriter.commit`, so an
interrupted recording never leaves a half-written folder under the final name. The
reader accepts any folder in the SPEC layout, including a real camera's without meta.json.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demograsp.camera import CameraIntrinsics
from demograsp.errors import FormatError, InputError, NotFoundError

__all__ = [
    "DEMO_FORMAT",
    "DEMO_FORMAT_VERSION",
    "INTRINSIC_PATH",
    "META_PATH",
    "COLOR_PATH",
    "DEPTH_PATH",
    "MASK_PATH",
    "GT_INFO_PATH",
    "GT_ARRAYS_PATH",
    "GT_MASK_PATH",
    "MASK_BACKGROUND",
    "MASK_HAND",
    "MASK_OBJECT",
    "DemoFolderWriter",
    "DemoFolder",
    "read_demo_folder",
    "depth_to_mm",
]

DEMO_FORMAT = "demograsp-demonstration"
DEMO_FORMAT_VERSION = 1
INTRINSIC_PATH = "intrinsic.json"
META_PATH = "meta.json"
COLOR_PATH = "color/{index:06d}.png"
DEPTH_PATH = "depth/{index:06d}.png"
MASK_PATH = "mask/{index:06d}.png"
GT_INFO_PATH = "gt/info.json"
GT_ARRAYS_PATH = "gt/frames.npz"
GT_MASK_PATH = "gt/mask/{index:06d}.png"
MASK_BACKGROUND, MASK_HAND, MASK_OBJECT = 0, 1, 2
_PNG_COMPRESSION = 3  # fast to write; the files are written once per frame


def depth_to_mm(depth_m: np.ndarray) -> np.ndarray:
    """Metric depth to uint16 millimetres (0 stays 0 = no reading; beyond 65.535 m dropped)."""
    mm = np.round(np.asarray(depth_m, dtype=np.float64) * 1000.0)
    return np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)


def _write_png(path: Path, array: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(array).save(path, compress_level=_PNG_COMPRESSION)


def _is_demo_folder(path: Path) -> bool:
    return (path / INTRINSIC_PATH).is_file() or (path / COLOR_PATH.format(index=0)).is_file()


class DemoFolderWriter:
    """Writes one demonstration folder; use as a context manager (aborts on error).

    Args:
        out_dir: the final folder.
        intrinsics: the camera's intrinsics (written to intrinsic.json).
        overwrite: replace an existing demonstration folder at ``out_dir``.
        write_masks: also write the top-level optional ``mask/`` (the same 0/1/2 masks as gt/).

    Raises:
        InputError: ``out_dir`` exists and is not empty (without ``overwrite``), or it is
            not a demonstration folder (even with ``overwrite``: nothing else is deleted).
    """

    def __init__(self, out_dir: Path, intrinsics: CameraIntrinsics, overwrite: bool = False, write_masks: bool = False):
        self.out_dir = Path(out_dir)
        self.intrinsics = intrinsics
        self.write_masks = write_masks
        self.frame_count = 0
        if self.out_dir.exists():
            if not self.out_dir.is_dir():
                raise InputError(f"--out {self.out_dir}: exists and is not a folder; choose another path")
            if any(self.out_dir.iterdir()):
                if not overwrite:
                    raise InputError(
                        f"--out {self.out_dir}: folder exists and is not empty; "
                        "pass --overwrite to replace it or choose another path"
                    )
                if not _is_demo_folder(self.out_dir):
                    raise InputError(
                        f"--out {self.out_dir}: not a demonstration folder (no {INTRINSIC_PATH}); "
                        "refusing to replace it even with --overwrite"
                    )
        self.partial = self.out_dir.with_name(self.out_dir.name + ".partial")
        if self.partial.exists():
            shutil.rmtree(self.partial)  # left over from an interrupted run of ours
        dirs = ["color", "depth", "gt/mask"] + (["mask"] if write_masks else [])
        for sub in dirs:
            (self.partial / sub).mkdir(parents=True)
        (self.partial / INTRINSIC_PATH).write_text(json.dumps(intrinsics.to_open3d_json(), indent=2))

    def __enter__(self) -> DemoFolderWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def add_frame(self, rgb: np.ndarray, depth_m: np.ndarray, mask: np.ndarray) -> int:
        """Write the next frame: RGB (H, W, 3) uint8, depth (H, W) metres, mask (H, W) 0/1/2."""
        h, w = self.intrinsics.height, self.intrinsics.width
        if rgb.shape != (h, w, 3) or depth_m.shape != (h, w) or mask.shape != (h, w):
            raise ValueError(f"frame shapes {rgb.shape}, {depth_m.shape}, {mask.shape} do not match {w}x{h}")
        index = self.frame_count
        _write_png(self.partial / COLOR_PATH.format(index=index), np.ascontiguousarray(rgb, dtype=np.uint8))
        _write_png(self.partial / DEPTH_PATH.format(index=index), depth_to_mm(depth_m))
        mask8 = np.asarray(mask, dtype=np.uint8)
        _write_png(self.partial / GT_MASK_PATH.format(index=index), mask8)
        if self.write_masks:
            _write_png(self.partial / MASK_PATH.format(index=index), mask8)
        self.frame_count += 1
        return index

    def write_gt(self, arrays: dict[str, np.ndarray], info: dict) -> None:
        """Ground truth: numeric per-frame arrays (npz) and their description (JSON)."""
        for name, value in arrays.items():
            if np.asarray(value).dtype == object:
                raise ValueError(f"gt array {name!r} has dtype object; only numeric arrays are stored")
        np.savez_compressed(self.partial / GT_ARRAYS_PATH, **{k: np.asarray(v) for k, v in arrays.items()})
        info = {
            "format": DEMO_FORMAT,
            "format_version": DEMO_FORMAT_VERSION,
            **info,
            "arrays": {k: list(np.asarray(v).shape) for k, v in arrays.items()},
        }
        (self.partial / GT_INFO_PATH).write_text(json.dumps(info, indent=2))

    def commit(self, meta: dict) -> Path:
        """Write meta.json and move the folder into place; returns the final path."""
        meta = {"format": DEMO_FORMAT, "format_version": DEMO_FORMAT_VERSION, "frames": self.frame_count, **meta}
        (self.partial / META_PATH).write_text(json.dumps(meta, indent=2))
        if self.out_dir.exists():
            shutil.rmtree(self.out_dir)
        self.partial.rename(self.out_dir)
        return self.out_dir

    def abort(self) -> None:
        """Remove the partial folder."""
        shutil.rmtree(self.partial, ignore_errors=True)


@dataclass
class DemoFolder:
    """A demonstration folder opened for reading (frames are read lazily)."""

    root: Path
    intrinsics: CameraIntrinsics
    frame_count: int
    meta: dict = field(default_factory=dict)
    has_masks: bool = False

    def _png(self, template: str, index: int) -> np.ndarray:
        from PIL import Image

        if not 0 <= index < self.frame_count:
            raise IndexError(f"frame {index} out of range 0..{self.frame_count - 1}")
        path = self.root / template.format(index=index)
        try:
            with Image.open(path) as image:
                return np.asarray(image)
        except (OSError, ValueError) as exc:
            raise FormatError(f"{path}: not a readable PNG ({exc})") from None

    def color(self, index: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        return self._png(COLOR_PATH, index)[..., :3]

    def depth_m(self, index: int) -> np.ndarray:
        """(H, W) float32 metres, 0 = no reading."""
        return self._png(DEPTH_PATH, index).astype(np.float32) / 1000.0

    def mask(self, index: int) -> np.ndarray | None:
        """The optional top-level mask (0/1/2), or None when the folder has none."""
        return self._png(MASK_PATH, index) if self.has_masks else None

    def gt_mask(self, index: int) -> np.ndarray:
        """Ground-truth mask (evaluation only)."""
        return self._png(GT_MASK_PATH, index)

    def gt(self) -> tuple[dict, dict[str, np.ndarray]]:
        """Ground truth (evaluation only): (info dict, per-frame arrays).

        Raises:
            NotFoundError: the folder has no gt/ (a real recording).
        """
        info_path, arrays_path = self.root / GT_INFO_PATH, self.root / GT_ARRAYS_PATH
        if not arrays_path.is_file():
            raise NotFoundError(f"{self.root}: has no ground truth ({GT_ARRAYS_PATH}); only simulated demos do")
        try:
            info = json.loads(info_path.read_text())
            with np.load(arrays_path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise FormatError(f"{self.root}: unreadable ground truth ({exc})") from None
        return info, arrays


def read_demo_folder(path: Path) -> DemoFolder:
    """Open a demonstration folder and check its layout.

    Raises:
        NotFoundError: no such folder.
        FormatError: intrinsic.json missing or malformed, no frames, colour/depth frames
            not paired, or a meta.json of a newer format version.
    """
    root = Path(path)
    if not root.is_dir():
        raise NotFoundError(f"demonstration folder {root} does not exist")
    try:
        intrinsics = CameraIntrinsics.from_open3d_json(json.loads((root / INTRINSIC_PATH).read_text()))
    except FileNotFoundError:
        raise FormatError(f"{root}: no {INTRINSIC_PATH} (Open3D PinholeCameraIntrinsic JSON)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{root / INTRINSIC_PATH}: not valid JSON ({exc})") from None
    meta: dict = {}
    if (root / META_PATH).is_file():
        try:
            meta = json.loads((root / META_PATH).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise FormatError(f"{root / META_PATH}: not valid JSON ({exc})") from None
        version = meta.get("format_version", DEMO_FORMAT_VERSION)
        if not isinstance(version, int) or version > DEMO_FORMAT_VERSION:
            raise FormatError(
                f"{root / META_PATH}: format_version {version!r} is newer than this software "
                f"reads ({DEMO_FORMAT_VERSION}); upgrade demograsp"
            )
    colors = sorted(p.name for p in (root / "color").glob("*.png"))
    depths = sorted(p.name for p in (root / "depth").glob("*.png"))
    if not colors:
        raise FormatError(f"{root}: no frames in color/ (expected color/000000.png ...)")
    expected = [COLOR_PATH.format(index=i).split("/")[1] for i in range(len(colors))]
    if colors != expected or depths != expected:
        raise FormatError(
            f"{root}: color/ and depth/ must hold the same numbered frames 000000.png .. "
            f"({len(colors)} colour, {len(depths)} depth)"
        )
    masks = sorted(p.name for p in (root / "mask").glob("*.png"))
    if masks and masks != expected:
        raise FormatError(f"{root}: mask/ must hold one mask per frame ({len(masks)} for {len(colors)} frames)")
    return DemoFolder(root, intrinsics, len(colors), meta, bool(masks))
