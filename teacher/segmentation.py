"""Hand / object segmentation of RGB-D frames (the paper's Mask R-CNN stage, here a compact CNN).

The hand and the object it holds are the nearest things to the camera (about 0.3-0.8 m in
a demonstration), walls and clutter are farther. So a frame is first cropped to a square
around its nearest depth readings (:func:`crop_box`); the crop is resampled to
``input_size_px`` and a small U-Net (:func:`build_segnet`) labels it background / hand (with
forearm) / object from RGB plus normalised depth. Its logits are resampled back onto the
crop's full-resolution pixels (everything outside the crop is background), so the
boundaries are as fine as the input image's. A small object in a crop that also holds a long
forearm is then a few dozen network pixels across and each finger on it a few, so the network
looks again, closer (``close_look``): a second pass over a square about the first pass's
object pixels (:func:`close_box`), whose labels replace the first pass's inside it. Training
samples use the very same crops (the first and, about the true object pixels, the close one)
and resampling (:func:`sample_crops`), so there is no train/test gap in the geometry.

The network is trained from scratch on the project's own renders of training shapes held
by varied hands (``demograsp teacher train-segmenter``, :mod:`teacher.segmenter_training`);
the shipped weights are ``teacher/weights/segmenter.pt`` with the manifest
``segmenter.json`` (data, seed, settings, sha256 of the weights, validation IoU).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.demo_folder import MASK_BACKGROUND, MASK_HAND, MASK_OBJECT
from demograsp.errors import FormatError, InputError, NotFoundError

__all__ = [
    "SegmenterConfig",
    "SegmenterTrainingConfig",
    "crop_grid",
    "CropBox",
    "crop_box",
    "close_box",
    "refine_with_depth",
    "sample_crops",
    "network_input",
    "build_segnet",
    "Segmenter",
    "WEIGHTS_PATH",
    "MANIFEST_FORMAT",
    "LABELS",
]

WEIGHTS_PATH = Path(__file__).resolve().parent / "weights" / "segmenter.pt"
MANIFEST_FORMAT = "demograsp-segmenter"
MANIFEST_VERSION = 1
LABELS = {"background": MASK_BACKGROUND, "hand": MASK_HAND, "object": MASK_OBJECT}


class SegmenterConfig(Section):
    """The segmenter's crop and network (stored in the weights' manifest; the weights need them).

    Attributes:
        input_size_px: side of the square network input.
        channels: feature channels of the encoder's four levels (each halves the resolution).
        head_channels: channels of the full-input-resolution refinement layer.
        near_percentile: the crop's "nearest" depth is this percentile of the valid readings
            (robust to single noisy pixels).
        foreground_range_m: readings up to this far behind the nearest count as foreground.
        foreground_max_m: and never farther than this from the camera: a frame whose nearest
            readings lie beyond it has no hand and no object (all background, confidence 0).
        crop_margin: the foreground's bounding box grows by this share of its size on each side.
        min_crop_px: smallest crop side (pixels of the frame).
        depth_scale_m: network depth input = (depth - nearest) / depth_scale_m.
        depth_refine: at full resolution, let the depth settle the boundary against the background
            (:func:`refine_with_depth`).
        depth_gate_m: a reading this far behind the foreground's depth range is background.
        grow_px: background-labelled pixels this close to the hand or object, with a reading in the
            foreground's range, join them.
        close_look: look again, closer, at the object (:func:`close_box`): a second pass of the
            network over a square around the first pass's object pixels, whose labels replace the
            first pass's there. A small object in a long-armed crop is a few dozen network pixels,
            and the fingers on it a few each; the close look sees it two to three times larger.
        close_scale: the close square's side, in sides of the object pixels' bounding box.
        close_min_zoom: look closer only where the close square is at least this many times
            smaller than the first crop (else the second pass sees nothing new).
        threads: torch CPU threads for inference.
    """

    input_size_px: int = 160
    channels: tuple[int, int, int, int] = (16, 32, 64, 96)
    head_channels: int = 8
    near_percentile: float = 1.0
    foreground_range_m: float = 0.5
    foreground_max_m: float = 0.95
    crop_margin: float = 0.12
    min_crop_px: int = 64
    depth_scale_m: float = 0.5
    depth_refine: bool = True
    depth_gate_m: float = 0.05
    grow_px: int = 5
    close_look: bool = True
    close_scale: float = Field(1.6, ge=1.0, le=4.0)
    close_min_zoom: float = Field(1.3, ge=1.0)
    threads: int = 2


class SegmenterTrainingConfig(Section):
    """How the segmenter is trained (recorded in the manifest).

    Attributes:
        steps: optimiser steps.
        batch_size: crops per step.
        learning_rate: peak of the one-cycle schedule (AdamW).
        weight_decay: AdamW's.
        class_weights: cross-entropy weights of background, hand, object.
        dice_weight: weight of the soft IoU term.
        pre_crop: the in-memory pre-crop is this many times the crop (room for the jitter).
        pre_crop_px: its side in pixels.
        scale_jitter, shift_jitter, rotation_jitter_rad: of the training crops (shift in crop sides).
        colour_jitter: per-channel gain and offset range of the RGB input.
        near_jitter_m: the crop's nearest depth is moved by up to this much.
        threads: torch CPU threads (1: on the shared 2-core development machine two threads ran
            five times slower, each waiting on the other's core).
        loader_workers: processes that read the data's PNGs.
        count, val_count: frames of data made when ``--data`` is not given.
    """

    steps: int = Field(3000, ge=1)
    batch_size: int = Field(16, ge=1)
    learning_rate: float = Field(4e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    class_weights: tuple[float, float, float] = (0.5, 1.0, 1.5)
    dice_weight: float = Field(1.0, ge=0)
    pre_crop: float = Field(1.35, ge=1.0)
    pre_crop_px: int = 224
    scale_jitter: tuple[float, float] = (0.85, 1.2)
    shift_jitter: float = 0.07
    rotation_jitter_rad: float = 0.2
    colour_jitter: float = 0.2
    near_jitter_m: float = 0.03
    threads: int = 1
    loader_workers: int = 2
    count: int = 3000
    val_count: int = 300


@dataclass(frozen=True)
class CropBox:
    """A square crop of a frame: left/top edge and side in pixels (pixel k spans [k, k+1)), and the
    nearest depth (metres) that the network's depth input is measured from, and the farthest
    depth counted as foreground.
    """

    u0: float
    v0: float
    side: float
    near_m: float
    far_m: float = 0.95


def crop_box(depth_m: np.ndarray, config: SegmenterConfig = SegmenterConfig()) -> CropBox:
    """The square around the nearest depth readings (the hand and what it holds)."""
    h, w = depth_m.shape
    readings = depth_m[::2, ::2]  # every fourth pixel is plenty for a percentile
    readings = readings[readings > 0]
    if readings.size < 16:  # nothing seen: the whole frame
        side = float(max(h, w))
        return CropBox((w - side) / 2.0, (h - side) / 2.0, side, 0.5, config.foreground_max_m)
    near = float(np.percentile(readings, config.near_percentile))
    far = max(min(near + config.foreground_range_m, config.foreground_max_m), near + 0.05)
    foreground = (depth_m > 0) & (depth_m <= far)
    rows, cols = np.flatnonzero(foreground.any(axis=1)), np.flatnonzero(foreground.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    side = max(float(r1 - r0), float(c1 - c0))
    side = max(side * (1.0 + 2.0 * config.crop_margin), float(config.min_crop_px))
    return CropBox((c0 + c1) / 2.0 - side / 2.0, (r0 + r1) / 2.0 - side / 2.0, side, near, far)


def close_box(labels: np.ndarray, box: CropBox, config: SegmenterConfig = SegmenterConfig()) -> CropBox | None:
    """The square the network looks at again, closer (``config.close_look``): ``close_scale`` times the
    bounding box of the object pixels of ``labels`` (their 1st to 99th percentile of rows and of
    columns: a stray pixel does not widen it), about its centre, at the depths of the first crop
    ``box``. None where there are too few object pixels or the square would not be at least
    ``close_min_zoom`` times smaller than ``box``.
    """
    rows, cols = np.nonzero(np.asarray(labels) == MASK_OBJECT)
    if rows.size < 16:
        return None
    r0, r1 = np.percentile(rows, [1.0, 99.0])
    c0, c1 = np.percentile(cols, [1.0, 99.0])
    side = max(float(r1 - r0 + 1), float(c1 - c0 + 1)) * config.close_scale
    side = max(side, float(config.min_crop_px))
    if box.side < config.close_min_zoom * side:
        return None
    cu, cv = (c0 + c1 + 1) / 2.0, (r0 + r1 + 1) / 2.0
    return CropBox(cu - side / 2.0, cv - side / 2.0, side, box.near_m, box.far_m)


def crop_grid(boxes, size: int, width: int, height: int, jitter=None):
    """grid_sample grids (B, size, size, 2) that resample each box from a width x height image.

    ``jitter`` (B, 4): per box extra (scale, du, dv in box sides, rotation rad), for training.
    """
    import torch

    t = (torch.arange(size, dtype=torch.float32) + 0.5) / size - 0.5  # box coordinates in [-0.5, 0.5)
    gy, gx = torch.meshgrid(t, t, indexing="ij")
    out = []
    for k, box in enumerate(boxes):
        x, y = gx, gy
        side, cu, cv = box.side, box.u0 + box.side / 2.0, box.v0 + box.side / 2.0
        if jitter is not None:
            s, du, dv, rot = (float(v) for v in jitter[k])
            c, sn = math.cos(rot), math.sin(rot)
            x, y = c * gx - sn * gy, sn * gx + c * gy
            side, cu, cv = side * s, cu + du * box.side, cv + dv * box.side
        u = cu + x * side  # pixel-edge coordinates
        v = cv + y * side
        out.append(torch.stack([2.0 * u / width - 1.0, 2.0 * v / height - 1.0], dim=-1))
    return torch.stack(out)


def network_input(rgb, depth, near_m, config: SegmenterConfig):
    """The network's 5 input channels from resampled crops: RGB in [-0.5, 0.5], depth from the
    nearest reading in ``depth_scale_m`` units, and the share of valid depth.

    Args:
        rgb: (B, 3, N, N) float in [0, 255]. depth: (B, 1, N, N) metres (0 = none), valid share
            folded in by the resampling. near_m: (B,) nearest depth per crop.
    """
    import torch

    valid = (depth > 0).float()
    rel = (depth - near_m.view(-1, 1, 1, 1)) / config.depth_scale_m
    rel = torch.where(valid > 0, rel.clamp(-1.0, 4.0), torch.zeros_like(rel))
    return torch.cat([rgb / 255.0 - 0.5, rel, valid], dim=1)


def sample_crops(rgb, depth, boxes, config: SegmenterConfig, jitter=None, labels=None):
    """Resample crops of a batch of frames to the network's input size.

    Args:
        rgb: (B, 3, H, W) float tensor (0-255). depth: (B, 1, H, W) metres.
        boxes: one :class:`CropBox` per frame (in the frames' pixel coordinates).
        jitter: optional (B, 4) training jitter, see :func:`crop_grid`.
        labels: optional (B, 1, H, W) float tensor of labels, resampled by nearest neighbour.

    Returns:
        (network input (B, 5, N, N), labels (B, N, N) long or None).
    """
    import torch
    import torch.nn.functional as F

    n = config.input_size_px
    grid = crop_grid(boxes, n, rgb.shape[-1], rgb.shape[-2], jitter)
    rgb_c = F.grid_sample(rgb, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    # depth by nearest neighbour: a blend of hand and wall depth would be a surface that is not there
    depth_c = F.grid_sample(depth, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    near = torch.tensor([b.near_m for b in boxes], dtype=torch.float32)
    x = network_input(rgb_c, depth_c, near, config)
    if labels is None:
        return x, None
    lab = F.grid_sample(labels, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    return x, lab[:, 0].round().long()


def _conv(cin: int, cout: int, stride: int = 1):
    import torch.nn as nn

    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def build_segnet(config: SegmenterConfig = SegmenterConfig()):
    """The network: a four-level U-Net (each level two 3x3 convolutions, the first strided), bilinear
    upsampling with skip connections, and a refinement layer at the input resolution.
    """
    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    c0, c1, c2, c3 = config.channels
    cin = 5

    class _SegNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.e0 = nn.Sequential(_conv(cin, c0, 2), _conv(c0, c0))
            self.e1 = nn.Sequential(_conv(c0, c1, 2), _conv(c1, c1))
            self.e2 = nn.Sequential(_conv(c1, c2, 2), _conv(c2, c2))
            self.e3 = nn.Sequential(_conv(c2, c3, 2), _conv(c3, c3), _conv(c3, c3))
            self.d2 = _conv(c3 + c2, c2)
            self.d1 = _conv(c2 + c1, c1)
            self.d0 = _conv(c1 + c0, c0)
            self.refine = _conv(c0 + cin, config.head_channels)
            self.head = nn.Conv2d(config.head_channels, len(LABELS), 1)

        def forward(self, x):
            def up(a, like):
                return F.interpolate(a, size=like.shape[-2:], mode="bilinear", align_corners=False)

            x0 = self.e0(x)
            x1 = self.e1(x0)
            x2 = self.e2(x1)
            x3 = self.e3(x2)
            y = self.d2(torch.cat([up(x3, x2), x2], 1))
            y = self.d1(torch.cat([up(y, x1), x1], 1))
            y = self.d0(torch.cat([up(y, x0), x0], 1))
            return self.head(self.refine(torch.cat([up(y, x), x], 1)))

    return _SegNet()


def refine_with_depth(logits, depth_m: np.ndarray, box: CropBox, config: SegmenterConfig) -> np.ndarray:
    """Labels of a region from its full-resolution logits (3, h, w), with the depth settling the
    boundary against the background where there is a reading.

    Hand and object are the nearest things and the background is farther (walls, clutter), so a
    reading beyond the crop's foreground range (plus ``depth_gate_m``) is background, and a pixel the
    network calls background right next to the hand or object (within ``grow_px``) whose reading is
    in the foreground range is theirs (the likelier of the two). Pixels without a reading (the
    sensor loses many at depth edges) keep the network's label. The hand/object boundary is the
    network's alone.
    """
    import torch
    import torch.nn.functional as F

    # argmax over the three logits by comparisons (the first of equal ones wins, as argmax; a
    # fraction of the time of torch's argmax over the leading dimension)
    l0, l1, l2 = logits[0], logits[1], logits[2]
    fg = torch.where(l2 > l1, 2, 1)  # the likelier of hand and object
    labels = torch.where(torch.maximum(l1, l2) > l0, fg, 0)
    if not config.depth_refine:
        return labels.to(torch.uint8).numpy()
    depth = torch.from_numpy(np.ascontiguousarray(depth_m))
    valid = depth > 0
    labels = torch.where(valid & (depth > box.far_m + config.depth_gate_m), 0, labels)
    if config.grow_px > 0:
        k, r = 2 * config.grow_px + 1, config.grow_px
        near_fg = (labels > 0).float()[None, None]  # a square max filter, as two passes (the same result)
        near_fg = F.max_pool2d(
            F.max_pool2d(near_fg, (1, k), stride=1, padding=(0, r)), (k, 1), stride=1, padding=(r, 0)
        )
        grow = (near_fg[0, 0] > 0) & (labels == 0) & valid & (depth <= box.far_m)
        labels = torch.where(grow, fg, labels)
    return labels.to(torch.uint8).numpy()


def _check_frame(rgb, depth_m, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    rgb = np.asarray(rgb)
    depth = np.asarray(depth_m)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"segmenter{where}: rgb must be uint8 of shape (H, W, 3), got {rgb.dtype} {rgb.shape}")
    if depth.ndim != 2 or depth.shape != rgb.shape[:2]:
        raise InputError(f"segmenter{where}: depth must be (H, W) = {rgb.shape[:2]} metres, got {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise InputError(f"segmenter{where}: depth must be float metres, got {depth.dtype} (divide mm by 1000)")
    if min(rgb.shape[:2]) < 16:
        raise InputError(f"segmenter{where}: frame {rgb.shape[1]}x{rgb.shape[0]} is too small (at least 16x16)")
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)  # NaN / <= 0: no reading
    return rgb, depth


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class Segmenter:
    """The trained segmenter: frames in, label images (0 background, 1 hand, 2 object) out.

    Use :meth:`load`; then :meth:`predict` one frame or :meth:`predict_many` a batch.
    """

    def __init__(self, net, config: SegmenterConfig, manifest: dict | None = None):
        self.net = net.eval()
        self.config = config
        self.manifest = manifest or {}

    @classmethod
    def load(cls, path: Path | None = None) -> Segmenter:
        """Load weights (default: the shipped ``teacher/weights/segmenter.pt``) and their manifest
        (the same name, ``.json``), on the CPU.

        Raises:
            NotFoundError: no weights at ``path``.
            FormatError: no or a wrong manifest, or weights whose sha256 is not the manifest's.
        """
        import torch

        path = Path(path) if path is not None else WEIGHTS_PATH
        manifest_path = path.with_suffix(".json")
        if not path.is_file():
            raise NotFoundError(
                f"segmenter weights {path} not found; make them with `demograsp teacher train-segmenter`"
            )
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise FormatError(f"segmenter manifest {manifest_path}: unreadable ({exc})") from None
        if manifest.get("format") != MANIFEST_FORMAT or manifest.get("format_version", 0) > MANIFEST_VERSION:
            raise FormatError(f"segmenter manifest {manifest_path}: not a {MANIFEST_FORMAT} v{MANIFEST_VERSION} file")
        digest = _sha256(path)
        if manifest.get("weights_sha256") != digest:
            raise FormatError(f"segmenter weights {path}: sha256 {digest[:12]}.. is not the manifest's; retrain")
        # weights whose manifest predates the close look were trained without it
        config = SegmenterConfig.model_validate({"close_look": False, **manifest["segmenter"]})
        net = build_segnet(config)
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            net.load_state_dict(state)
        except (RuntimeError, ValueError, KeyError) as exc:
            raise FormatError(f"segmenter weights {path}: do not fit the manifest's network ({exc})") from None
        return cls(net, config, manifest)

    def predict(self, rgb: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, float]:
        """Label one frame.

        Args:
            rgb: (H, W, 3) uint8. depth_m: (H, W) float metres, 0 or NaN = no reading.

        Returns:
            (labels (H, W) uint8 in {0 background, 1 hand, 2 object}, confidence: the mean
            probability of the winning label over the pixels labelled hand or object, 0 if none).

        Raises:
            InputError: wrong shapes or types.
        """
        return self.predict_many([rgb], [depth_m])[0]

    def predict_many(self, rgbs, depths, batch_size: int = 8) -> list[tuple[np.ndarray, float]]:
        """Label a sequence of frames (of one size), ``batch_size`` at a time; as :meth:`predict`."""
        import torch

        rgbs, depths = list(rgbs), list(depths)
        if len(rgbs) != len(depths):
            raise InputError(f"segmenter: {len(rgbs)} colour images but {len(depths)} depth images")
        frames = [_check_frame(r, d, f" frame {k}") for k, (r, d) in enumerate(zip(rgbs, depths))]
        if len({f[0].shape for f in frames}) > 1:
            raise InputError("segmenter: the frames of one call must all have the same size")
        torch.set_num_threads(self.config.threads)
        out = []
        with torch.inference_mode():
            for start in range(0, len(frames), batch_size):
                out += self._batch(frames[start : start + batch_size])
        return out

    def _input(self, rgb: np.ndarray, depth: np.ndarray, box: CropBox):
        import torch

        h, w = depth.shape
        # one pixel more on each side: the bilinear taps of the outermost samples
        r0, r1 = max(int(math.floor(box.v0)) - 1, 0), min(int(math.ceil(box.v0 + box.side)) + 1, h)
        c0, c1 = max(int(math.floor(box.u0)) - 1, 0), min(int(math.ceil(box.u0 + box.side)) + 1, w)
        if r1 <= r0 or c1 <= c0:
            r0, r1, c0, c1 = 0, h, 0, w
        # copies (np.array): the frames may be read-only views, which torch will not wrap
        rgb_t = torch.from_numpy(np.array(rgb[r0:r1, c0:c1])).permute(2, 0, 1)[None].float()
        depth_t = torch.from_numpy(np.array(depth[r0:r1, c0:c1]))[None, None]
        local = CropBox(box.u0 - c0, box.v0 - r0, box.side, box.near_m, box.far_m)
        return sample_crops(rgb_t, depth_t, [local], self.config)[0]

    def _batch(self, frames) -> list[tuple[np.ndarray, float]]:
        import torch

        h, w = frames[0][1].shape
        boxes = [crop_box(depth, self.config) for _, depth in frames]
        # resample each crop from its own region of the frame (less to convert than the whole frame)
        x = torch.cat([self._input(rgb, depth, box) for (rgb, depth), box in zip(frames, boxes)])
        logits = self.net(x)
        results = []
        for k, box in enumerate(boxes):
            prob = torch.softmax(logits[k : k + 1], dim=1)
            labels = np.zeros((h, w), dtype=np.uint8)
            if box.near_m > self.config.foreground_max_m:  # nothing within a hand's reach of the camera
                results.append((labels, 0.0))
                continue
            self._paint(labels, logits[k], frames[k][1], box)
            winner = prob[0].max(0)
            found = winner.indices > 0
            confidence = float(winner.values[found].mean()) if bool(found.any()) else 0.0
            results.append((labels, confidence))
        if self.config.close_look:
            # (a frame with nothing near holds no object pixels, so no square)
            squares = [close_box(labels, box, self.config) for (labels, _), box in zip(results, boxes)]
            close = [(k, square) for k, square in enumerate(squares) if square is not None]
            if close:
                x = torch.cat([self._input(*frames[k], b) for k, b in close])
                logits = self.net(x)
                for (k, b), frame_logits in zip(close, logits):
                    self._paint(results[k][0], frame_logits, frames[k][1], b)
        return results

    def _paint(self, labels: np.ndarray, logits, depth: np.ndarray, box: CropBox) -> None:
        """Write the labels of the box's own pixels (at full resolution: the logits sampled back at
        the pixels' centres, the depth settling the background) into ``labels``, in place.
        """
        import torch
        import torch.nn.functional as F

        h, w = labels.shape
        c0, c1 = max(int(math.floor(box.u0)), 0), min(int(math.ceil(box.u0 + box.side)), w)
        r0, r1 = max(int(math.floor(box.v0)), 0), min(int(math.ceil(box.v0 + box.side)), h)
        if c1 <= c0 or r1 <= r0:
            return
        u = (torch.arange(c0, c1, dtype=torch.float32) + 0.5 - box.u0) / box.side * 2.0 - 1.0
        v = (torch.arange(r0, r1, dtype=torch.float32) + 0.5 - box.v0) / box.side * 2.0 - 1.0
        gv, gu = torch.meshgrid(v, u, indexing="ij")
        grid = torch.stack([gu, gv], dim=-1)[None]
        full = F.grid_sample(logits[None], grid, mode="bilinear", align_corners=False)[0]
        labels[r0:r1, c0:c1] = refine_with_depth(full, depth[r0:r1, c0:c1], box, self.config)
