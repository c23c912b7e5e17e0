"""What stands behind a demonstration: a plain wall, clutter, textured surfaces, or nothing.

Builders are chosen by name from :data:`BACKGROUNDS`; each takes the PyBullet client, a
generator (seeded by the appearance's ``background_seed``), the appearance config, the
camera height and a folder for texture files, builds static bodies in the world and
returns a description of what it built (stored in ``gt/info.json``). Everything is at
least ``wall_distance_m`` / ``table_edge_distance_m`` / ``clutter_distance_m`` from the camera
(which sits at (0, 0, camera height) looking along +x), behind the held object.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sim.config import AppearanceConfig
from sim.demonstrator.textures import load_texture, random_colour, texture_image

__all__ = ["BACKGROUNDS", "build_background"]


def _box(client: int, half, position, yaw: float, rgba) -> int:
    import pybullet as p

    half = [float(v) for v in half]
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=client)
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    quat = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    return p.createMultiBody(0.0, collision, visual, [float(v) for v in position], quat, physicsClientId=client)


def _surface_texture(rng) -> tuple[str, np.ndarray]:
    """A pattern tiled a few times: PyBullet maps a texture once over each face of a box, metres wide."""
    pattern, image = texture_image(rng, size_px=128)
    tiles = int(rng.integers(1, 7))
    return pattern, np.tile(image, (tiles, tiles, 1))


def _wall(client, rng, config: AppearanceConfig, height_m: float, textured: bool, folder: Path) -> dict:
    import pybullet as p

    distance = float(rng.uniform(*config.wall_distance_m))
    yaw = math.radians(float(rng.uniform(-config.wall_yaw_deg, config.wall_yaw_deg)))
    colour = random_colour(rng, (0.0, 0.7), (0.25, 1.0))
    half = (0.02, 1.5 * distance + 0.5, 1.2 * distance + 0.5)
    # a turned wall comes nearer towards one side of the view: keep its nearest visible point at ``distance``
    centre = distance * (1.0 + 0.7 * math.tan(abs(yaw)))
    body = _box(client, half, (centre + 0.02, 0.0, height_m), yaw, (*colour, 1.0) if not textured else (1, 1, 1, 1))
    out = {"wall_distance_m": round(distance, 4), "wall_yaw_rad": round(yaw, 4)}
    if textured:
        pattern, image = _surface_texture(rng)
        texture = load_texture(client, image, folder, "wall")
        p.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=client)
        out["wall_texture"] = pattern
    else:
        out["wall_rgb"] = [round(float(v), 4) for v in colour]
    return out


def _table(client, rng, config: AppearanceConfig, height_m: float, folder: Path) -> dict:
    import pybullet as p

    edge = float(rng.uniform(*config.table_edge_distance_m))
    top = height_m - float(rng.uniform(*config.table_drop_m))
    depth, width = 1.2, 3.0
    yaw = math.radians(float(rng.uniform(-15.0, 15.0)))
    body = _box(client, (depth / 2, width / 2, top / 2), (edge + depth / 2, 0.0, top / 2), yaw, (1, 1, 1, 1))
    pattern, image = _surface_texture(rng)
    p.changeVisualShape(body, -1, textureUniqueId=load_texture(client, image, folder, "table"), physicsClientId=client)
    return {"table_edge_distance_m": round(edge, 4), "table_top_z_m": round(top, 4), "table_texture": pattern}


def _plain(client, rng, config, height_m, folder) -> dict:
    return _wall(client, rng, config, height_m, False, folder)


def _textured(client, rng, config, height_m, folder) -> dict:
    parts = ("wall", "table", "both")[int(rng.integers(0, 3))]
    out: dict = {"surfaces": parts}
    if parts in ("wall", "both"):
        out.update(_wall(client, rng, config, height_m, True, folder))
    if parts in ("table", "both"):
        out.update(_table(client, rng, config, height_m, folder))
    return out


def _clutter(client, rng, config: AppearanceConfig, height_m: float, folder) -> dict:
    """Static boxes of random size and colour in front of the camera, behind the object."""
    boxes = []
    for _ in range(int(rng.integers(*config.clutter_count))):
        half = rng.uniform(0.04, 0.18, size=3)
        distance = rng.uniform(*config.clutter_distance_m)
        position = [distance, rng.uniform(-0.55, 0.55) * distance, height_m + rng.uniform(-0.4, 0.3)]
        colour = [*rng.uniform(0.15, 0.95, size=3), 1.0]
        _box(client, half, position, rng.uniform(0, math.pi), colour)
        boxes.append([round(float(v), 4) for v in position])
    return {"clutter_boxes": boxes}


def _nothing(client, rng, config, height_m, folder) -> dict:
    return {}


BACKGROUNDS: dict[str, Callable[..., dict]] = {
    "plain": _plain,
    "clutter": _clutter,
    "textured": _textured,
    "none": _nothing,
}


def build_background(
    client: int, kind: str, seed: int, config: AppearanceConfig, camera_height_m: float, folder: Path
) -> dict:
    """Build the named background (a key of :data:`BACKGROUNDS`); returns what was built."""
    rng = np.random.default_rng(seed)
    return {"kind": kind, **BACKGROUNDS[kind](client, rng, config, camera_height_m, Path(folder))}
