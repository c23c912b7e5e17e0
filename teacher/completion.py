"""Stage 3b: shape completion, a 3D U-Net that fills in what the demonstration never saw.

After the paper: the object's volume, resampled into a grid around it, goes through a 3D
U-Net with skip connections (encoder down to a code at 2^3, decoder back to the grid) that
predicts occupancy; trained with the class-averaged focal loss (gamma 2: positives and
negatives averaged separately). The paper's grid is 64^3; ours is 32^3 on the CPU (see
the README: 64^3 trains at about 1.5 samples/s on 2 cores).

The input is what the demonstration says about each voxel
(:func:`demograsp.volume_grid.observe`): observed object surface, and space a camera ray
passed through (free). The prediction is merged with it: observed free space stays free,
observed surface stays put (:func:`merge`); the merged field is meshed by marching cubes
and only the completed surface away from the observed one joins the record, so the fused
surface is never moved or removed (:func:`complete`).

Frames: everything in the MODEL frame (the camera frame of the first fused frame).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.errors import FormatError

__all__ = [
    "CompletionConfig",
    "CompletionNet",
    "Completer",
    "Completion",
    "focal_loss",
    "merge",
    "complete",
    "WEIGHTS_DIR",
]

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
WEIGHTS_FORMAT = "demograsp-completion"


class CompletionConfig(Section):
    """Shape completion in the teacher.

    Attributes:
        weights: the network's weights (default: the shipped ones, manifest beside them).
        views: fused frames (evenly spread) whose depth carves the free space.
        threshold: occupancy probability above which a voxel is solid (default: the weights'
            manifest's, chosen on the validation shapes by ``train-completion``).
        far_voxels: completed surface farther than this many voxels from every observed
            point joins the record (nearer, the observed surface is kept as it is).
        min_far_m: ... and never nearer than this.
        warn_below_confidence: the teacher warns when completion's confidence is lower.
        flips: the prediction is the mean over the grid's 8 mirror images
            (:meth:`Completer.predict`); on the validation shapes IoU 0.804 -> 0.812 at the
            threshold 0.7; the 8 go through the network as one batch (the completion stage
            0.3-0.4 s a demonstration on 2 cores).
    """

    weights: Path | None = None
    views: int = Field(36, ge=1, le=600)
    threshold: float | None = Field(None, gt=0, lt=1)
    far_voxels: float = Field(1.5, ge=0)
    min_far_m: float = Field(0.006, ge=0)
    warn_below_confidence: float = Field(0.5, ge=0, le=1)
    flips: bool = True


def _torch():
    import torch

    return torch


def _block(torch, c_in: int, c_out: int):
    nn = torch.nn
    return nn.Sequential(
        nn.Conv3d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm3d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv3d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm3d(c_out),
        nn.ReLU(inplace=True),
    )


def CompletionNet(in_channels: int = 2, channels: tuple[int, ...] = (16, 32, 64, 96), code: int = 128):
    """The 3D U-Net: ``len(channels)`` levels, each halving the grid, a code at the bottom.

    Input (B, in_channels, G, G, G), output (B, 1, G, G, G) occupancy logits; G divisible by
    ``2 ** len(channels)``.
    """
    torch = _torch()
    nn = torch.nn

    class _UNet3d(nn.Module):
        def __init__(self):
            super().__init__()
            self.down = nn.ModuleList()
            c = in_channels
            for width in channels:
                self.down.append(_block(torch, c, width))
                c = width
            self.pool = nn.MaxPool3d(2)
            self.code = _block(torch, c, code)
            self.up = nn.ModuleList()
            self.merge = nn.ModuleList()
            c = code
            for width in reversed(channels):
                self.up.append(nn.ConvTranspose3d(c, width, 2, stride=2))
                self.merge.append(_block(torch, 2 * width, width))
                c = width
            self.head = nn.Conv3d(c, 1, 1)

        def forward(self, x):
            skips = []
            for block in self.down:
                x = block(x)
                skips.append(x)
                x = self.pool(x)
            x = self.code(x)
            for up, block, skip in zip(self.up, self.merge, reversed(skips)):
                x = block(torch.cat([up(x), skip], dim=1))
            return self.head(x)

    return _UNet3d()


def focal_loss(logits, target, gamma: float = 2.0):
    """Class-averaged focal loss: the mean over occupied voxels of ``-(1-p)^gamma log p`` plus
    the mean over empty ones of ``-p^gamma log(1-p)``, halved (a class that is absent adds 0).
    """
    torch = _torch()
    F = torch.nn.functional
    target = target.to(logits.dtype)
    p = torch.sigmoid(logits)
    log_p, log_not_p = F.logsigmoid(logits), F.logsigmoid(-logits)
    pos = target > 0.5
    neg = ~pos
    loss_pos = (-((1 - p) ** gamma) * log_p)[pos]
    loss_neg = (-(p**gamma) * log_not_p)[neg]
    zero = logits.sum() * 0.0
    mean_pos = loss_pos.mean() if pos.any() else zero
    mean_neg = loss_neg.mean() if neg.any() else zero
    return 0.5 * (mean_pos + mean_neg)


def sha256_of(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class Completer:
    """The trained network, on CPU, with its manifest."""

    def __init__(self, net, manifest: dict):
        self.net = net.eval()
        self.manifest = manifest
        self.grid = int(manifest["grid"])
        self.threshold = float(manifest.get("threshold", 0.5))

    @classmethod
    def load(cls, weights: Path | None = None) -> Completer:
        """Load the weights and check them against their manifest (``<weights>.json`` beside them).

        Raises:
            FormatError: missing or changed weights, or a manifest of another format.
        """
        torch = _torch()
        path = Path(weights) if weights else WEIGHTS_DIR / "completion.pt"
        manifest_path = path.with_suffix(".json")
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise FormatError(
                f"completion weights manifest {manifest_path}: unreadable ({exc}); "
                "run `demograsp teacher train-completion` or teach with --no-completion"
            ) from None
        if manifest.get("format") != WEIGHTS_FORMAT:
            raise FormatError(f"{manifest_path}: format {manifest.get('format')!r}, expected {WEIGHTS_FORMAT!r}")
        if not path.is_file() or sha256_of(path) != manifest.get("weights_sha256"):
            raise FormatError(
                f"completion weights {path}: missing or not the ones its manifest names; "
                "run `demograsp teacher train-completion` to make them again"
            )
        net = CompletionNet(**manifest["network"])
        net.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        return cls(net, manifest)

    def predict(self, observed: np.ndarray, flips: bool = False) -> np.ndarray:
        """Occupancy probability (G, G, G) of one observation grid (2, G, G, G).

        ``flips``: the mean over the grid mirrored along each combination of its axes (8
        passes, each mirrored back; the network was trained on every symmetry of the cube,
        so each pass is as good a guess and their mean a steadier one).
        """
        import itertools

        torch = _torch()
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(observed, dtype=np.float32))[None]
            if not flips:
                return torch.sigmoid(self.net(x))[0, 0].numpy()
            flips_dims = [[2 + k for k in range(3) if m[k]] for m in itertools.product((False, True), repeat=3)]
            batch = torch.cat([torch.flip(x, dims) if dims else x for dims in flips_dims])  # one batch: 4x faster
            y = torch.sigmoid(self.net(batch))
            total = sum(torch.flip(y[i : i + 1], dims) if dims else y[i : i + 1] for i, dims in enumerate(flips_dims))
            return (total / 8.0)[0, 0].numpy()


def merge(probability: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """The completed occupancy field: the prediction where nothing was observed, 0 where space
    was seen free, 1 where the surface was seen.
    """
    from demograsp.volume_grid import FREE, SURFACE

    field = np.asarray(probability, dtype=np.float32).copy()
    field[observed[FREE] > 0] = 0.0
    field[observed[SURFACE] > 0] = 1.0
    return field


def field_mesh(field: np.ndarray, box, level: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marching cubes of a field on ``box`` (padded, so the surface is closed): vertices (model
    frame, metres), faces (counter-clockwise seen from outside) and outward vertex normals.
    """
    from skimage.measure import marching_cubes

    padded = np.pad(field, 1)
    if padded.max() <= level or padded.min() >= level:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    vertices, faces, normals, _ = marching_cubes(padded, level, spacing=(box.voxel_m,) * 3)
    vertices = vertices + np.asarray(box.origin_m) - 0.5 * box.voxel_m  # padded index 1 = voxel 0's centre
    # for a field that is high inside, skimage's normals point out and its triangles wind inwards
    return vertices.astype(np.float64), faces[:, ::-1].astype(np.int64), normals.astype(np.float64)


@dataclass
class Completion:
    """Stage output.

    Attributes:
        box: the grid (model frame).
        observed: (2, G, G, G) what the demonstration said (surface, free).
        probability: (G, G, G) the network's occupancy.
        field: (G, G, G) the merged field (:func:`merge`).
        added_points, added_normals: completed surface points (model frame) far from the observed.
        added_vertices, added_faces: the completed mesh's triangles far from the observed surface.
        confidence: mean of |2p - 1| over the voxels the demonstration left unknown (1 = sure).
        weights_sha256: the network that ran.
        threshold: the field above this is solid.
        flips: the probability is the mean over the grid's 8 mirror images.
    """

    box: object
    observed: np.ndarray
    probability: np.ndarray
    field: np.ndarray
    added_points: np.ndarray
    added_normals: np.ndarray
    added_vertices: np.ndarray
    added_faces: np.ndarray
    confidence: float
    weights_sha256: str
    threshold: float = 0.5
    flips: bool = False

    def without(self, drop_point: np.ndarray, drop_vertex: np.ndarray) -> Completion:
        """The completion less the added points and mesh vertices flagged (their triangles go too)."""
        keep = ~np.asarray(drop_vertex, dtype=bool)
        faces = self.added_faces[keep[self.added_faces].all(axis=1)] if len(self.added_faces) else self.added_faces
        remap = np.cumsum(keep) - 1
        return replace(
            self,
            added_points=self.added_points[~drop_point],
            added_normals=self.added_normals[~drop_point],
            added_vertices=self.added_vertices[keep],
            added_faces=remap[faces] if len(faces) else faces,
        )

    def solid(self) -> np.ndarray:
        """(G, G, G) bool: the completed solid."""
        return self.field > self.threshold

    def provenance(self) -> dict:
        return {
            "ran": True,
            "requested": True,
            "weights_sha256": self.weights_sha256,
            "grid": int(self.box.size),
            "voxel_m": round(float(self.box.voxel_m), 5),
            "threshold": float(self.threshold),
            "flips": bool(self.flips),
            "confidence": round(float(self.confidence), 4),
            "added_points": int(len(self.added_points)),
            "added_triangles": int(len(self.added_faces)),
        }


def complete(
    points_model: np.ndarray,
    views: list,
    config: CompletionConfig = CompletionConfig(),
    completer: Completer | None = None,
) -> Completion:
    """Complete the observed object surface ``points_model`` (model frame) seen in ``views``
    (:class:`demograsp.volume_grid.DepthView`, full depth images).
    """
    from scipy.spatial import cKDTree

    from demograsp.volume_grid import FREE, SURFACE, grid_around, observe

    completer = completer or Completer.load(config.weights)
    box = grid_around(points_model, completer.grid)
    observed = observe(box, points_model, views)
    probability = completer.predict(observed, flips=config.flips)
    field = merge(probability, observed)
    threshold = config.threshold if config.threshold is not None else completer.threshold
    vertices, faces, normals = field_mesh(field, box, threshold)
    far = max(config.far_voxels * box.voxel_m, config.min_far_m)
    if len(vertices):
        distance, _ = cKDTree(points_model).query(vertices)
        is_far = distance > far
    else:
        is_far = np.zeros(0, dtype=bool)
    kept = faces[is_far[faces].all(axis=1)] if len(faces) else faces
    used = np.unique(kept)
    remap = np.full(len(vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    unknown = (observed[SURFACE] == 0) & (observed[FREE] == 0)
    confidence = float(np.mean(np.abs(2 * probability[unknown] - 1))) if unknown.any() else 1.0
    return Completion(
        box,
        observed,
        probability,
        field,
        vertices[is_far],
        normals[is_far],
        vertices[used],
        remap[kept] if len(kept) else np.zeros((0, 3), np.int64),
        confidence,
        completer.manifest.get("weights_sha256", ""),
        threshold,
        config.flips,
    )
