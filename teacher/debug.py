"""``demograsp teach --debug-dir DIR``: pictures and meshes to look at, and an HTML page tying them up.

- ``masks_NNN.png``: a few frames with the masks over them (hand red, object green);
- ``keypoints.png``: the fitted hand's 21 keypoints and the grasp projected into the first frame;
- ``object.ply`` (the record's object mesh: the fused surface, plus the completed one when
  shape completion ran), ``completion.ply`` (the whole completed surface, marching cubes of
  the merged occupancy), ``hand_points.ply`` (fused hand surface), ``hand_fit.ply`` (the
  fitted hand), all in the object frame; ``trajectory.json`` (the tracked poses);
- ``index.html``.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

__all__ = ["write_debug"]

_HAND_RGB = np.array([230, 40, 40], float)
_OBJECT_RGB = np.array([40, 200, 60], float)
# Bones between keypoints (MANO order) for the drawing.
_BONES = (
    [(0, 1), (1, 2), (2, 3), (3, 4)]
    + [(0, 5 + 4 * f) for f in range(4)]
    + [(5 + 4 * f + i, 6 + 4 * f + i) for f in range(4) for i in range(3)]
)


def _overlay(rgb: np.ndarray, labels: np.ndarray) -> np.ndarray:
    out = rgb.astype(float).copy()
    for value, colour in ((1, _HAND_RGB), (2, _OBJECT_RGB)):
        m = labels == value
        out[m] = 0.45 * out[m] + 0.55 * colour
    return out.astype(np.uint8)


def _project(points_camera: np.ndarray, k) -> np.ndarray:
    z = np.maximum(points_camera[:, 2], 1e-6)
    return np.stack([k.fx * points_camera[:, 0] / z + k.cx, k.fy * points_camera[:, 1] / z + k.cy], axis=1)


def _keypoint_image(result, path: Path) -> None:
    from PIL import Image, ImageDraw

    frames, fit = result.frames, result.hand_fit
    first = int(np.flatnonzero(result.fusion.track.used)[0])
    T = result.fusion.track.T_camera_model[first]
    kp = fit.keypoints_model @ T[:3, :3].T + T[:3, 3]
    uv = _project(kp, frames.intrinsics)
    image = Image.fromarray(_overlay(frames.color[first], result.labels[first]))
    draw = ImageDraw.Draw(image)
    for a, b in _BONES:
        draw.line([tuple(uv[a]), tuple(uv[b])], fill=(255, 255, 0), width=2)
    for i, (u, v) in enumerate(uv):
        r = 4 if i in (0, 4, 8) else 2
        draw.ellipse([u - r, v - r, u + r, v + r], fill=(0, 120, 255) if i in (0, 4, 8) else (255, 255, 255))
    g = result.grasp.grasp
    T_mo = result.T_model_object
    palm = T @ T_mo @ g.T_F_palm
    tip = palm[:3, 3] + 0.08 * palm[:3, 2]
    (pu, pv), (tu, tv) = _project(np.stack([palm[:3, 3], tip]), frames.intrinsics)
    draw.line([(pu, pv), (tu, tv)], fill=(255, 0, 255), width=3)
    image.save(path)


def write_debug(result, out_dir: Path) -> Path:
    """Write the debug files of one teaching run; returns the HTML page's path."""
    from PIL import Image

    from library.codecs import encode_ply
    from teacher.record import transform_points

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = result.frames
    picks = np.linspace(0, frames.count - 1, min(6, frames.count)).astype(int)
    mask_files = []
    for i in picks:
        name = f"masks_{i:03d}.png"
        Image.fromarray(_overlay(frames.color[i], result.labels[i])).save(out / name)
        mask_files.append(name)
    _keypoint_image(result, out / "keypoints.png")
    g = result.record.geometry
    (out / "object.ply").write_bytes(encode_ply(g.vertices_m, g.faces))
    T_object_model = np.linalg.inv(result.T_model_object)
    hand_pc = result.fusion.hand_cloud()
    hand_points = hand_pc.point.positions.numpy() if "positions" in hand_pc.point else np.zeros((0, 3))
    (out / "hand_points.ply").write_bytes(
        encode_ply(transform_points(T_object_model, hand_points), np.zeros((0, 3), np.int32))
    )
    if result.completion is not None:
        from teacher.completion import field_mesh

        c = result.completion
        vertices, faces, _ = field_mesh(c.field, c.box, c.threshold)
        (out / "completion.ply").write_bytes(encode_ply(transform_points(T_object_model, vertices), faces))
    hand = result.record.grasps[0].hand
    (out / "hand_fit.ply").write_bytes(encode_ply(hand.vertices_m, hand.faces))
    track = result.fusion.track
    (out / "trajectory.json").write_text(
        json.dumps(
            {
                "frame": "T_camera_model per frame (model = camera frame 0), row-major",
                "status": track.status,
                "T_camera_model": [T.reshape(-1).round(6).tolist() for T in track.T_camera_model],
                "fitness": [None if not np.isfinite(f) else round(float(f), 4) for f in track.fitness],
                "rmse_m": [None if not np.isfinite(r) else round(float(r), 6) for r in track.rmse_m],
            }
        )
    )
    (out / "thumbnail.png").write_bytes(result.record.thumbnail_png)
    summary = result.summary()
    rows = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(json.dumps(v))}</td></tr>" for k, v in summary.items()
    )
    images = "".join(f'<img src="{f}" width="32%">' for f in mask_files)
    page = out / "index.html"
    title = html.escape(summary["name"])
    page.write_text(f"""<!doctype html><html><head><meta charset="utf-8"><title>teach {title}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}img{{max-width:100%}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left}}</style></head><body>
<h1>Teaching '{html.escape(summary["name"])}'</h1>
<table>{rows}</table>
<h2>Masks (hand red, object green)</h2>{images}
<h2>Fitted hand and grasp in the first frame</h2>
<p>Keypoints (blue: wrist, thumb tip, index tip), bones (yellow), the HSR palm's approach axis (magenta).</p>
<img src="keypoints.png" width="60%"> <img src="thumbnail.png">
<h2>Meshes (object frame)</h2>
<p><a href="object.ply">object.ply</a> (the record's object), <a href="completion.ply">completion.ply</a>
(completed surface, when completion ran), <a href="hand_points.ply">hand_points.ply</a> (fused hand
surface), <a href="hand_fit.ply">hand_fit.ply</a> (fitted hand), <a href="trajectory.json">trajectory.json</a>.</p>
</body></html>""")
    return page
