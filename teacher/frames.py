"""Stage 1: read a demonstration folder into memory, checking everything a user can get wrong.

The teacher reads only ``color/``, ``depth/``, ``intrinsic.json`` and ``meta.json`` (and
``mask/`` when the user asks for it with ``--masks``); never ``gt/``. Every problem is an
:class:`~demograsp.errors.InputError` or :class:`~demograsp.errors.FormatError` naming the
file and what to do, raised before any work is done.
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demograsp.camera import CameraIntrinsics
from demograsp.demo_folder import COLOR_PATH, DEPTH_PATH, MASK_PATH, read_demo_folder
from demograsp.errors import FormatError, InputError

__all__ = ["DemoFrames", "load_frames", "demo_digest"]


@dataclass
class DemoFrames:
    """A whole demonstration in memory.

    Attributes:
        root: the folder.
        intrinsics: the camera model.
        color: (N, H, W, 3) uint8 RGB.
        depth_mm: (N, H, W) uint16 millimetres, 0 = no reading.
        masks: (N, H, W) uint8 user masks (0 background, 1 hand, 2 object), or None.
        meta: meta.json (may be empty).
        digest: sha256 over the frames' files (identifies the demonstration).
    """

    root: Path
    intrinsics: CameraIntrinsics
    color: np.ndarray
    depth_mm: np.ndarray
    masks: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    digest: str = ""

    @property
    def count(self) -> int:
        return len(self.depth_mm)


def _read_png(path: Path) -> tuple[np.ndarray, str, bytes]:
    from PIL import Image

    try:
        raw = path.read_bytes()
        with Image.open(path) as image:
            mode = image.mode
            array = np.asarray(image)
    except (OSError, ValueError, SyntaxError) as exc:
        raise FormatError(f"{path}: not a readable PNG image ({exc}); re-export the frame as PNG") from None
    return array, mode, raw


def demo_digest(frame_digests: list[bytes]) -> str:
    """sha256 over the per-frame digests, in frame order."""
    h = hashlib.sha256()
    for d in frame_digests:
        h.update(d)
    return h.hexdigest()


def load_frames(demo_dir: Path, use_masks: bool = False, max_frames: int = 2000, workers: int = 2) -> DemoFrames:
    """Read and check every frame of a demonstration folder.

    Args:
        demo_dir: the folder (SPEC "Demonstration folder").
        use_masks: also read the optional ``mask/`` (the user's ``--masks``).
        max_frames: refuse longer recordings (they would not fit the memory budget).
        workers: threads decoding PNGs.

    Raises:
        NotFoundError: no such folder.
        FormatError: missing/malformed intrinsics, unreadable images, unpaired frames.
        InputError: frames of the wrong kind or size, all-zero depth, masks asked for but absent.
    """
    folder = read_demo_folder(Path(demo_dir))
    root, k, n = folder.root, folder.intrinsics, folder.frame_count
    if n > max_frames:
        raise InputError(f"{root}: {n} frames; at most {max_frames} are taught at once (drop frames or split it)")
    if use_masks and not folder.has_masks:
        raise InputError(f"{root}: --masks given but the folder has no mask/ with one PNG per frame")
    color = np.empty((n, k.height, k.width, 3), np.uint8)
    depth = np.empty((n, k.height, k.width), np.uint16)
    masks = np.empty((n, k.height, k.width), np.uint8) if use_masks else None

    def load(i: int) -> bytes:
        """Read, check and store frame i; returns the sha256 of its files."""
        where = f"{root}: frame {i:06d}"
        c, c_mode, c_raw = _read_png(root / COLOR_PATH.format(index=i))
        d, d_mode, d_raw = _read_png(root / DEPTH_PATH.format(index=i))
        if c.ndim != 3 or c.shape[2] not in (3, 4) or c.dtype != np.uint8:
            raise InputError(f"{where}: color must be 8-bit RGB, got mode {c_mode} of shape {c.shape}")
        if d.ndim != 2 or d.dtype.kind not in "ui" or d_mode not in ("I;16", "I;16B", "I;16L", "I"):
            raise InputError(f"{where}: depth must be a 16-bit single-channel PNG in millimetres, got mode {d_mode}")
        if c.shape[:2] != (k.height, k.width) or d.shape != (k.height, k.width):
            raise InputError(
                f"{where}: color {c.shape[1]}x{c.shape[0]} and depth {d.shape[1]}x{d.shape[0]} must both be "
                f"{k.width}x{k.height} as intrinsic.json says"
            )
        if d.min() < 0 or d.max() > 65535:
            raise InputError(f"{where}: depth values outside 0..65535 mm")
        color[i] = c[..., :3]
        depth[i] = d.astype(np.uint16)
        digest = hashlib.sha256(c_raw)
        digest.update(d_raw)
        if masks is not None:
            m, m_mode, m_raw = _read_png(root / MASK_PATH.format(index=i))
            if m.shape != (k.height, k.width) or m.dtype.kind not in "ui" or m.max() > 2:
                raise InputError(f"{where}: mask must be {k.width}x{k.height} with values 0, 1, 2 (mode {m_mode})")
            masks[i] = m.astype(np.uint8)
            digest.update(m_raw)
        return digest.digest()

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        frame_digests = list(pool.map(load, range(n)))
    if not depth.any():
        raise InputError(
            f"{root}: every depth frame is all zero (no readings); check the depth stream and its unit "
            "(16-bit millimetres)"
        )
    return DemoFrames(root, k, color, depth, masks, dict(folder.meta), demo_digest(frame_digests))
