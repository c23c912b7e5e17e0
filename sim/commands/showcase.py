"""``demograsp demo`` (``make demo``): the whole system, end to end, with a report.

1. a seeded table scene with the built-in objects, seen by the HSR head camera
   (RGB, depth, segmentation overlay);
2. a simulated human demonstration of the mug (a hand turning it once) written as a
   demonstration folder, with a contact sheet;
3. the teacher learns the mug from that folder alone (``demograsp teach``, a subprocess)
   into a fresh library;
4. grasp trials through the real processes: a library service and a grasper service are
   started, the grasper is sent each trial's head-camera frame over zenoh, the simulated
   HSR executes what it answers and physics decides; the same trials with oracle grasps
   (true pose, the ceiling) beside them.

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


def _teach_step(out: Path, obj: str) -> dict:
    """``demograsp teach`` on the demonstration folder (no ground truth, no masks), a subprocess."""
    import shutil

    from sim.evaluation.teaching import run_step

    library = out / "library"
    shutil.rmtree(library, ignore_errors=True)
    cmd = [sys.executable, "-m", "demograsp.cli", "teach", str(out / f"demo_{obj}"), "--name", obj]
    cmd += ["--library", str(library), "--json", "--debug-dir", str(out / "teach_debug")]
    t0 = time.perf_counter()
    summary = json.loads(run_step(cmd, f"teaching {obj} from the demonstration"))
    return {"library": str(library), "summary": summary, "seconds": time.perf_counter() - t0}


def _trials_step(library: Path, obj: str, trials: int, quiet: bool) -> dict:
    from demograsp import keys
    from demograsp.progress import progress_bar
    from sim.evaluation.harness import run_trials, summarize
    from sim.evaluation.processes import start_services

    out = {}
    services = start_services(library, keys.DEFAULT_NAMESPACE)
    try:
        options = {"endpoint": services.endpoint, "namespace": keys.DEFAULT_NAMESPACE}
        for method in ("demograsp", "oracle"):
            bar = progress_bar(trials, f"{method} grasps", unit="trial", enabled=not quiet)
            with bar:
                results = run_trials(
                    [obj],
                    trials,
                    seed0=0,
                    source=method,
                    progress=bar,
                    source_options=options if method == "demograsp" else None,
                )
            out[method] = {"summary": summarize(results), "trials": [r.to_dict() for r in results]}
    finally:
        services.stop()
    return out


def _html(report: dict) -> str:
    from sim.evaluation.report import summary_table_html

    demo = report["demonstration"]
    taught = report["taught"]["summary"]
    teach_line = (
        f"Version {taught.get('version')} of {report['taught']['library']}: "
        f"{taught.get('frames_used')} frames fused, masks by the {taught.get('mask_source')}, "
        f"grasp kind {taught.get('grasp_kind')}, {report['taught']['seconds']:.0f} s."
    )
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
<h2>3. Taught from the demonstration</h2>
<p>{html.escape(teach_line)} The teacher's debug page: <a href="teach_debug/index.html">teach_debug</a>.</p>
<h2>4. Grasp trials through the library and grasper services (physics decides)</h2>
<h3>DemoGrasp (the taught record, the grasper over zenoh)</h3>
{summary_table_html(report["trials"]["demograsp"]["summary"])}
<h3>Oracle (true object pose; the ceiling, not perception)</h3>
{summary_table_html(report["trials"]["oracle"]["summary"])}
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
    say(f"demo: 1/4 scene with {', '.join(objects)} seen by the HSR head camera")
    scene = _scene_step(out, objects, args.seed)
    say(f"demo: 2/4 simulated human demonstration of the mug ({args.frames} frames)")
    demo = _demo_step(out, "mug", args.frames, args.json)
    say("demo: 3/4 teaching the mug from the demonstration folder (demograsp teach)")
    taught = _teach_step(out, "mug")
    say(f"demo: 4/4 grasp trials through the library and grasper services, {args.trials} per method")
    trials = _trials_step(Path(taught["library"]), "mug", args.trials, args.json)
    report = {
        "note": "The teacher saw only the demonstration folder; the grasper only head-camera frames over zenoh "
        "and the library; success is decided by the physics. The record holds the fused surface plus what "
        "shape completion (a 3D U-Net trained only on training shapes) added.",
        "scene": scene,
        "demonstration": demo,
        "taught": taught,
        "trials": trials,
        "machine": machine_info(),
        "elapsed_s": time.perf_counter() - t0,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str))
    (out / "report.html").write_text(_html(report))
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        for method, result in trials.items():
            print(f"\n{method}:")
            print(format_table(result["summary"]))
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
    p.add_argument("--trials", type=int, default=5, help="grasp trials per method (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_run)
