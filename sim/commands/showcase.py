"""``demograsp demo`` (``make demo``): run what this build can do, end to end, with a report.

1. a seeded table scene with the built-in objects, seen by the HSR head camera
   (RGB, depth, segmentation overlay);
2. a simulated human demonstration (a hand turning an object once) written as a
   demonstration folder, with a contact sheet;
3. oracle grasp trials (true pose; the ceiling, not the DemoGrasp pipeline) on each
   built-in object, with a summary table.

Everything goes to ``--out`` (default ``out/demo``): PNGs, ``report.json`` and
``report.html``.
"""

from __future__ import annotations

import argparse
import html
import json
import sys
import time
from pathlib import Path

__all__ = ["register"]


def _depth_png(depth_m, path: Path) -> None:
    import numpy as np
    from PIL import Image

    valid = depth_m > 0
    lo, hi = (float(depth_m[valid].min()), float(depth_m[valid].max())) if valid.any() else (0.0, 1.0)
    norm = np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1)
    # near = bright; no reading = black
    img = np.where(valid, (255 * (1.0 - 0.8 * norm)), 0).astype(np.uint8)
    Image.fromarray(img).save(path)


def _overlay_png(rgb, labels, path: Path) -> None:
    import numpy as np
    from PIL import Image

    palette = np.array(
        [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240]],
        dtype=np.float64,
    )
    out = rgb.astype(np.float64).copy()
    for i, lab in enumerate(sorted(set(np.unique(labels).tolist()) - {-1})):
        m = labels == lab
        out[m] = 0.45 * out[m] + 0.55 * palette[i % len(palette)]
    Image.fromarray(out.astype(np.uint8)).save(path)


def _contact_sheet(demo_dir: Path, path: Path, count: int = 6) -> None:
    from PIL import Image

    frames = sorted((demo_dir / "color").glob("*.png"))
    picks = [frames[int(i * (len(frames) - 1) / max(count - 1, 1))] for i in range(min(count, len(frames)))]
    ims = [Image.open(f).convert("RGB") for f in picks]
    w, h = ims[0].size
    sheet = Image.new("RGB", (w * 3, h * ((len(ims) + 2) // 3)), "white")
    for k, im in enumerate(ims):
        sheet.paste(im, ((k % 3) * w, (k // 3) * h))
    sheet.thumbnail((1440, 960))
    sheet.save(path)


def _scene_step(out: Path, objects, seed: int) -> dict:
    from sim.world.world import SimWorld, WorldConfig

    world = SimWorld.create(WorldConfig(objects=objects, seed=seed))
    try:
        frame = world.capture()
        from demograsp.camera import HSR_HEAD_INTRINSICS
        from sim.world.render import render

        truth = render(world.client, world.robot.T_world_camera(), HSR_HEAD_INTRINSICS)  # labels for the overlay
        placed = [
            {"name": o.name, "xyz_m": [round(float(v), 4) for v in world.scene.pose(o.name)[:3, 3]]}
            for o in world.scene.objects
        ]
        object_ids = {o.body_id for o in world.scene.objects}
        labels = truth.segmentation.copy()
        labels[[[v not in object_ids for v in row] for row in labels]] = -1
    finally:
        world.close()
    from PIL import Image

    Image.fromarray(frame.rgb).save(out / "scene_rgb.png")
    _depth_png(frame.depth_m(), out / "scene_depth.png")
    _overlay_png(frame.rgb, labels, out / "scene_overlay.png")
    return {
        "objects": placed,
        "seed": seed,
        "T_base_camera": frame.T_base_camera.round(4).tolist(),
        "depth_valid_fraction": float((frame.depth_m() > 0).mean()),
    }


def _demo_step(out: Path, obj: str, frames: int, quiet: bool) -> dict:
    from demograsp.progress import progress_bar
    from sim.demonstrator.recorder import DemoConfig, record_demo

    config = DemoConfig(object_name=obj, grasp="side", frames=frames, seed=0)
    bar = progress_bar(config.frames_kept(), "demonstration", unit="frame", enabled=not quiet)
    with bar:
        summary = record_demo(config, out / f"demo_{obj}", overwrite=True, progress=bar)
    _contact_sheet(out / f"demo_{obj}", out / "demo_contact_sheet.png")
    return summary.to_dict()


def _trials_step(objects, trials: int, quiet: bool) -> tuple[list[dict], list[dict]]:
    from demograsp.progress import progress_bar
    from sim.evaluation.harness import run_trials, summarize

    bar = progress_bar(len(objects) * trials, "oracle grasps", unit="trial", enabled=not quiet)
    with bar:
        results = run_trials(objects, trials, seed0=0, progress=bar)
    return summarize(results), [r.to_dict() for r in results]


def _html(report: dict) -> str:
    from sim.evaluation.report import summary_table_html

    demo = report["demonstration"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>DemoGrasp demo</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}img{{max-width:100%}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px}}</style></head><body>
<h1>DemoGrasp demo report</h1>
<p>{html.escape(report["note"])}</p>
<h2>1. Scene seen by the HSR head camera</h2>
<p>Seed {report["scene"]["seed"]}; objects: {html.escape(", ".join(o["name"] for o in report["scene"]["objects"]))}.</p>
<img src="scene_rgb.png" width="32%"> <img src="scene_depth.png" width="32%"> <img src="scene_overlay.png" width="32%">
<h2>2. Simulated human demonstration</h2>
<p>{demo.get("frames_written", "")} frames of '{html.escape(str(demo.get("object_name", "")))}' held in a
{html.escape(str(demo.get("grasp", "")))} grasp, written to
<code>{html.escape(str(demo.get("out_dir", "")))}</code>.</p>
<img src="demo_contact_sheet.png">
<h2>3. Oracle grasps (true object pose; the ceiling, not perception)</h2>
{summary_table_html(report["oracle_summary"])}
<p>Machine: {html.escape(json.dumps(report["machine"]))}. Total {report["elapsed_s"]:.0f} s.</p>
</body></html>"""


def _run(args: argparse.Namespace) -> int:
    from demograsp.errors import InputError
    from sim.commands.evaluate import machine_info
    from sim.config import SimConfig
    from sim.evaluation.harness import format_table
    from sim.world.objects import builtin_objects

    if not 1 <= args.trials <= 100:
        raise InputError(f"--trials {args.trials}: must be 1 to 100")
    lo, hi = SimConfig().demonstrator.frames_allowed
    if not lo <= args.frames <= hi:
        raise InputError(f"--frames {args.frames}: must be {lo} to {hi}")
    t0 = time.perf_counter()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    objects = sorted(builtin_objects())
    say = (lambda *a: None) if args.json else (lambda *a: print(*a, file=sys.stderr, flush=True))
    say(f"demo: 1/3 scene with {', '.join(objects)} seen by the HSR head camera")
    scene = _scene_step(out, objects, args.seed)
    say(f"demo: 2/3 simulated human demonstration ({args.frames} frames)")
    demo = _demo_step(out, "mug", args.frames, args.json)
    say(f"demo: 3/3 oracle grasp trials, {args.trials} per object")
    summary, trials = _trials_step(objects, args.trials, args.json)
    report = {
        "note": "This build has the simulated world, the demonstrator and the library; the teacher and grasper "
        "are not built yet, so grasps here come from the true object pose (oracle).",
        "scene": scene,
        "demonstration": demo,
        "oracle_summary": summary,
        "oracle_trials": trials,
        "machine": machine_info(),
        "elapsed_s": time.perf_counter() - t0,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str))
    (out / "report.html").write_text(_html(report))
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        print(format_table(summary))
        print(f"\nreport: {out / 'report.html'} (JSON: {out / 'report.json'}); {report['elapsed_s']:.0f} s")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the demonstration job (make demo) and write an HTML report",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default: %(default)s)")
    p.add_argument("--seed", type=int, default=4, help="scene seed (default: %(default)s)")
    p.add_argument("--frames", type=int, default=120, help="demonstration frames (default: %(default)s)")
    p.add_argument("--trials", type=int, default=3, help="oracle trials per object (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_run)
