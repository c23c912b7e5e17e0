"""Procedural texture images (walls, table tops, training objects), drawn from a generator.

Each pattern is a function ``(rng, size_px) -> uint8 (size, size, 3)`` in the registry
:data:`TEXTURE_PATTERNS`; :func:`load_texture` writes one as a PNG into a folder and hands
it to PyBullet (``p.loadTexture``), whose TinyRenderer maps it over a body's visual shape.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["TEXTURE_PATTERNS", "texture_image", "load_texture", "random_colour"]


def random_colour(rng: np.random.Generator, saturation=(0.0, 1.0), value=(0.15, 1.0)) -> np.ndarray:
    """An RGB colour in [0, 1]^3 of uniform hue and the given saturation and value ranges."""
    import colorsys

    return np.array(colorsys.hsv_to_rgb(rng.uniform(0.0, 1.0), rng.uniform(*saturation), rng.uniform(*value)))


def _two_colours(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    a = random_colour(rng)
    b = random_colour(rng)
    if np.abs(a - b).sum() < 0.4:  # keep the pattern visible
        b = 1.0 - a
    return a, b


def _checker(rng, size):
    a, b = _two_colours(rng)
    cells = int(rng.integers(4, 24))
    i = (np.arange(size) * cells // size)[:, None] + (np.arange(size) * cells // size)[None, :]
    return np.where((i % 2 == 0)[..., None], a, b)


def _stripes(rng, size):
    a, b = _two_colours(rng)
    angle = rng.uniform(0.0, np.pi)
    period = rng.uniform(0.03, 0.25) * size
    y, x = np.mgrid[0:size, 0:size]
    phase = (x * np.cos(angle) + y * np.sin(angle)) / period
    t = (np.sin(2 * np.pi * phase) > rng.uniform(-0.5, 0.5)).astype(float)
    return a * t[..., None] + b * (1.0 - t[..., None])


def _smooth_noise(rng, size, cells):
    """Value noise: a coarse random grid, bilinearly upsampled to ``size``."""
    grid = rng.random((cells + 1, cells + 1))
    coords = np.linspace(0.0, cells, size, endpoint=False)
    i = coords.astype(int)
    f = coords - i
    rows = grid[i] * (1 - f)[:, None] + grid[i + 1] * f[:, None]
    return rows[:, i] * (1 - f)[None, :] + rows[:, i + 1] * f[None, :]


def _noise(rng, size):
    a, b = _two_colours(rng)
    t = sum(_smooth_noise(rng, size, c) / k for k, c in enumerate((4, 16, 64), start=1))
    t = (t - t.min()) / max(float(np.ptp(t)), 1e-9)
    return a * t[..., None] + b * (1.0 - t[..., None])


def _bricks(rng, size):
    brick, mortar = random_colour(rng, (0.3, 0.9), (0.3, 0.8)), random_colour(rng, (0.0, 0.2), (0.5, 0.95))
    rows = int(rng.integers(6, 20))
    h = size / rows
    w = 2.2 * h
    y, x = np.mgrid[0:size, 0:size].astype(float)
    row = (y // h).astype(int)
    xs = x + (row % 2) * w / 2
    joint = ((y % h) < 0.12 * h) | ((xs % w) < 0.12 * h)
    shade = 0.8 + 0.4 * rng.random((rows + 1, int(size / w) + 3))[row, (xs // w).astype(int)]
    out = brick * shade[..., None]
    out[joint] = mortar
    return out


def _wood(rng, size):
    base = random_colour(rng, (0.3, 0.7), (0.25, 0.75))
    y, x = np.mgrid[0:size, 0:size].astype(float) / size
    warp = _smooth_noise(rng, size, 6)
    rings = np.sin(2 * np.pi * (rng.uniform(8, 30) * (y + 0.15 * warp)))
    t = 0.75 + 0.25 * rings
    return base * t[..., None]


def _label(rng, size):
    """Bands of colour with blocks on them, like a printed box or can label."""
    out = np.tile(random_colour(rng), (size, size, 1))
    for _ in range(int(rng.integers(2, 7))):
        r0, r1 = np.sort(rng.integers(0, size, 2))
        c0, c1 = np.sort(rng.integers(0, size, 2))
        if rng.random() < 0.5:
            c0, c1 = 0, size
        out[r0 : r1 + 1, c0 : c1 + 1] = random_colour(rng)
    return out


TEXTURE_PATTERNS: dict[str, Callable[[np.random.Generator, int], np.ndarray]] = {
    "checker": _checker,
    "stripes": _stripes,
    "noise": _noise,
    "bricks": _bricks,
    "wood": _wood,
    "label": _label,
}


def texture_image(rng: np.random.Generator, pattern: str | None = None, size_px: int = 256) -> tuple[str, np.ndarray]:
    """A texture image (uint8 RGB, square); the pattern is drawn when not named. Returns (pattern, image)."""
    name = pattern if pattern is not None else str(rng.choice(sorted(TEXTURE_PATTERNS)))
    image = np.clip(TEXTURE_PATTERNS[name](rng, size_px), 0.0, 1.0)
    return name, (image * 255.0 + 0.5).astype(np.uint8)


def load_texture(client: int, image: np.ndarray, folder: Path, name: str) -> int:
    """Write ``image`` as ``folder/name.png`` and load it into PyBullet; returns the texture id."""
    import pybullet as p
    from PIL import Image

    path = Path(folder) / f"{name}.png"
    Image.fromarray(np.ascontiguousarray(image)).save(path)
    return p.loadTexture(str(path), physicsClientId=client)
