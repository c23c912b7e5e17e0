"""``demograsp demo`` (``make demo``): the whole system, end to end, with a report.

1. a seeded table scene with the built-in objects, seen by the HSR head camera
   (RGB, depth, segmentation overlay);
2. for each of ``--objects`` (three built-ins by default): a simulated human demonstration
   (a hand turning it once) written as a demonstration folder, with a contact sheet, and
   the teacher learning it from that folder alone (``demograsp teach``, a subprocess) into
   one fresh library;
3. grasp trials through the real processes on tables holding all the taught objects: a
   library service and a grasper service are started, the grasper is sent each trial's
   head-camera frame over zenoh with the target's name, the simulated HSR executes what it
   answers and physics decides; the same trials with oracle grasps (true pose, the
   ceiling) beside them.

Everything goes to ``--out`` (default ``out/demo``): PNGs, an image of each grasp,
``report.json`` and ``report.html``. Every process it starts is stopped at the end and on
Ctrl-C.
"""

from __future__ import annotations

import argparse
import html
import json
import sys
import time
from pathlib import Path

__all__ = ["register", "DEFAULT_OBJECTS"]

# Three of the four built-ins: the duck's demonstration on its seed (2) could not be tracked (README).
DEFAULT_OBJECTS = "mug,block,lego"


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


def _teach_step(out: Path, objects: list[str], frames: int, quiet: bool, say) -> dict:
    """A simulated demonstration of each object (``sim record-demo``), each taught from its folder
    alone (``demograsp teach``: segmenter masks, no ground truth) into a fresh library; subprocesses.
    """
    import shutil

    from demograsp.errors import InputError
    from sim.evaluation.teaching import teach_objects

    library = out / "library"
    shutil.rmtree(library, ignore_errors=True)
    shutil.rmtree(out / "teach_debug", ignore_errors=True)
    steps = {
        "record": f"recording a simulated demonstration ({frames} frames)",
        "teach": "teaching it from the folder alone (demograsp teach)",
    }

    def announce(name: str, step: str) -> None:
        say(f"demo: 2/3 {name}: {steps[step]}")

    taught = teach_objects(
        objects,
        [],
        library,
        frames=frames,
        demo_seed=0,
        work=out,
        show=not quiet,
        debug_dir=out / "teach_debug",
        announce=announce,
        keep_going=True,
    )
    some = not all("error" in entry for entry in taught["objects"].values())
    for name, entry in taught["objects"].items():
        _contact_sheet(Path(entry["demo"]), out / f"demo_{name}_contact_sheet.png")
        if "error" in entry:
            say(
                f"demo: 2/3 {name} was not taught ({entry['error']})"
                + ("; the trials go on without it" if some else "")
            )
    if not some:
        raise InputError(
            "no object could be taught from its demonstration (see the lines above); "
            f"the recordings and their contact sheets are in {out}"
        )
    return taught


def _trials_step(library: Path, objects: list[str], trials: int, workers: int, out: Path, quiet: bool) -> dict:
    """Grasp trials on tables holding every taught object, through the library and grasper services."""
    from demograsp import keys
    from demograsp.progress import progress_bar
    from sim.evaluation.harness import run_trials, summarize
    from sim.evaluation.processes import start_services

    results = {}
    services = start_services(library, keys.DEFAULT_NAMESPACE)
    try:
        options = {"endpoint": services.endpoint, "namespace": keys.DEFAULT_NAMESPACE}
        for method in ("demograsp", "oracle"):
            bar = progress_bar(len(objects) * trials, f"{method} grasps", unit="trial", enabled=not quiet)
            with bar:
                done = run_trials(
                    objects,
                    trials,
                    seed0=0,
                    others=len(objects) - 1,
                    source=method,
                    progress=bar,
                    workers=workers,
                    source_options=options if method == "demograsp" else None,
                    images_dir=out / "grasps" if method == "demograsp" else None,
                )
            results[method] = {"summary": summarize(done), "trials": [r.to_dict() for r in done]}
    finally:
        services.stop()
    return results


def _grasp_figure(trial: dict, out: Path) -> str:
    """One trial's picture (taken as the fingers close: a trial with no grasp executed has none) and caption."""
    from sim.evaluation.harness import TrialJob, trial_image_name

    name = trial_image_name(TrialJob(trial["target"], trial["seed"], None, ()))
    shown = f'<img src="grasps/{html.escape(name)}">' if (out / "grasps" / name).is_file() else "(no grasp executed)"
    outcome = "held" if trial["success"] else trial["reason"]
    caption = f"{html.escape(trial['target'])} (seed {trial['seed']}): {html.escape(outcome)}"
    return (
        f'<figure style="display:inline-block;width:31%;margin:4px">{shown}<figcaption>{caption}</figcaption></figure>'
    )


def _html(report: dict, out: Path) -> str:
    from sim.evaluation.report import summary_table_html

    rows = []
    for name, entry in report["taught"]["objects"].items():
        t = entry.get("teacher", {})
        if "error" in entry:
            cells = f'<td colspan="3">not taught: {html.escape(entry["error"])}</td>'
        else:
            cells = (
                f"<td>{t.get('frames_used')}</td><td>{html.escape(str(t.get('mask_source')))}</td>"
                f"<td>{html.escape(str(t.get('grasp_kind')))}</td>"
            )
        rows.append(
            f"<tr><td>{html.escape(name)}</td>{cells}<td>{entry['record_s']:.0f} + {entry['teach_s']:.0f}"
            f'</td><td><a href="teach_debug/{html.escape(name)}/index.html">debug page</a></td></tr>'
        )
        rows.append(f'<tr><td colspan="6"><img src="demo_{html.escape(name)}_contact_sheet.png" width="60%"></td></tr>')
    images = "".join(_grasp_figure(t, out) for t in report["trials"]["demograsp"]["trials"])
    objects = ", ".join(report["objects"])
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>DemoGrasp demo</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}img{{max-width:100%}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px}}</style></head><body>
<h1>DemoGrasp demo report</h1>
<p>{html.escape(report["note"])}</p>
<h2>1. Scene seen by the HSR head camera</h2>
<p>Seed {report["scene"]["seed"]}; objects: {html.escape(", ".join(o["name"] for o in report["scene"]["objects"]))}.</p>
<img src="scene_rgb.png" width="32%"> <img src="scene_depth.png" width="32%"> <img src="scene_overlay.png" width="32%">
<h2>2. Simulated human demonstrations, each taught from its folder alone</h2>
<p>Into version {report["library_version"]} of <code>{html.escape(report["taught"]["library"])}</code>.</p>
<table><tr><th>object</th><th>frames fused</th><th>masks by</th><th>grasp kind</th><th>record + teach (s)</th>
<th>teacher</th></tr>{"".join(rows)}</table>
<h2>3. Grasp trials with {html.escape(objects)} on the table together (physics decides)</h2>
<h3>DemoGrasp (the taught records; the grasper over zenoh, told only the target's name)</h3>
{summary_table_html(report["trials"]["demograsp"]["summary"])}
<h3>Oracle (true object pose; the ceiling, not perception)</h3>
{summary_table_html(report["trials"]["oracle"]["summary"])}
<h3>Each DemoGrasp grasp as the fingers close</h3>
{images}
<p>Machine: {html.escape(json.dumps(report["machine"]))}. Total {report["elapsed_s"]:.0f} s.</p>
</body></html>"""


def _objects(text: str) -> list[str]:
    from demograsp.errors import InputError
    from sim.world.objects import builtin_objects

    names = [n.strip() for n in text.split(",") if n.strip()]
    known = sorted(builtin_objects())
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(f"--objects: {', '.join(unknown)} not built in; choose from {', '.join(known)}")
    if not 1 <= len(names) <= len(known) or len(set(names)) != len(names):
        raise InputError(f"--objects {text!r}: give 1 to {len(known)} different built-in objects")
    return names


def _run(args: argparse.Namespace) -> int:
    from demograsp.errors import InputError
    from sim.commands.evaluate import machine_info
    from sim.config import SimConfig
    from sim.evaluation.harness import format_table
    from sim.world.objects import builtin_objects

    objects = _objects(args.objects)
    if not 1 <= args.trials <= 100:
        raise InputError(f"--trials {args.trials}: must be 1 to 100")
    if not 1 <= args.workers <= 16:
        raise InputError(f"--workers {args.workers}: must be 1 to 16")
    lo, hi = SimConfig().demonstrator.frames_allowed
    if not lo <= args.frames <= hi:
        raise InputError(f"--frames {args.frames}: must be {lo} to {hi}")
    t0 = time.perf_counter()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.json:
        say = lambda *a: None  # noqa: E731
    else:
        from tqdm import tqdm

        def say(text: str) -> None:
            tqdm.write(text, file=sys.stderr)
            sys.stderr.flush()

    scene_objects = sorted(builtin_objects())
    say(f"demo: 1/3 scene with {', '.join(scene_objects)} seen by the HSR head camera")
    scene = _scene_step(out, scene_objects, args.seed)
    taught = _teach_step(out, objects, args.frames, args.json, say)
    graspable = [n for n in objects if "error" not in taught["objects"][n]]
    say(
        f"demo: 3/3 grasp trials with {', '.join(graspable)} on the table together, through the library and "
        f"grasper services, {args.trials} per object and method"
    )
    trials = _trials_step(Path(taught["library"]), graspable, args.trials, args.workers, out, args.json)
    from library.store import Library

    with Library(Path(taught["library"]), create=False) as library:
        version = library.head_number()
    report = {
        "note": "The teacher saw only the demonstration folders; the grasper only head-camera frames over zenoh "
        "and the library; success is decided by the physics. Each record holds the fused surface plus what "
        "shape completion (a 3D U-Net trained only on training shapes) added.",
        "objects": graspable,
        "not_taught": sorted(set(objects) - set(graspable)),
        "scene": scene,
        "taught": taught,
        "library_version": version,
        "trials": trials,
        "machine": machine_info(),
        "elapsed_s": time.perf_counter() - t0,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str))
    (out / "report.html").write_text(_html(report, out))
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
    p.add_argument(
        "--objects",
        default=DEFAULT_OBJECTS,
        help="built-in objects to demonstrate, teach and grasp, comma-separated (default: %(default)s)",
    )
    p.add_argument("--frames", type=int, default=120, help="frames per demonstration (default: %(default)s)")
    p.add_argument("--trials", type=int, default=3, help="grasp trials per object and method (default: %(default)s)")
    p.add_argument(
        "--workers", type=int, default=2, help="trials in this many simulator processes (default: %(default)s)"
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_run)
