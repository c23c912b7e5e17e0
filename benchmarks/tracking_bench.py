"""Tracking benchmark: the teacher's tracking and fusion stage alone, against ground truth, run several times.

Usage: python benchmarks/tracking_bench.py DEMO_DIR [DEMO_DIR ...] [--runs 3] [--refine-rounds 0,2]
       [--variant "KEY=VALUE ..."]... [--json out/tracking_bench.json]

Each simulated demonstration folder is segmented once (the shipped segmenter: segmentation is
deterministic), then tracked and fused ``--runs`` times (``teacher.fusion.track_and_fuse``;
Open3D's parallel ICP sums in a different order each run, so runs differ). Every fused frame's
pose is compared with gt/ (allowed here, in a benchmark), both taken relative to the first
fused frame: the rotation angle and how far the object's origin is put off, RMS and max, and
the frames off by more than 5 degrees. Prints a row per run, and writes a JSON.

``--variant`` runs each folder once more per variant on the same masks: ``[teacher.fusion]``
settings as KEY=VALUE pairs, values in JSON (``--variant "pair_odometry=false pair_key_steps=[]"``:
the pose graph of tracked relative poses, the loop closure before its pairwise edges).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


class _Quiet:
    def update(self, n: int) -> None:
        pass


def errors(track, T_camera_object: np.ndarray) -> dict:
    """Per fused frame: the tracked pose against the true one, both relative to the first fused frame."""
    from demograsp.geometry import pose_error

    used = np.flatnonzero(track.used)
    first = track.first
    # the object as tracked (the first frame's true pose carried by the tracked motion) against the truth
    pairs = [pose_error(track.T_camera_model[t] @ T_camera_object[first], T_camera_object[t]) for t in used]
    trans = np.array([p[0] for p in pairs])
    rot = np.degrees([p[1] for p in pairs])
    return {
        "frames_used": len(used),
        "rot_rms_deg": float(np.sqrt(np.mean(rot**2))),
        "rot_max_deg": float(rot.max()),
        "trans_rms_mm": 1000 * float(np.sqrt(np.mean(trans**2))),
        "trans_max_mm": 1000 * float(trans.max()),
        "frames_over_5_deg": int((rot > 5.0).sum()),
        "loop_edges": int(track.loop_edges),
        # frames with no object pixels tracked by the hand (not fused, not in the figures above)
        "hand_frames": int(sum(s == "hand" for s in track.status)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("demos", nargs="+", type=Path, help="simulated demonstration folders (with gt/)")
    parser.add_argument("--runs", type=int, default=3, help="tracking runs per folder")
    parser.add_argument(
        "--refine-rounds",
        default=None,
        help="comma list of [teacher.fusion] refine_rounds to run each folder with (default: the config's; "
        "0,2: the ablation and the default, on the same masks)",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        help="[teacher.fusion] settings to run each folder with as well, KEY=VALUE pairs with JSON values, e.g. "
        '"pair_odometry=false pair_key_steps=[]" (repeat for several variants)',
    )
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "tracking_bench.json")
    args = parser.parse_args()

    import open3d as o3d
    from pydantic import ValidationError

    from demograsp.demo_folder import read_demo_folder
    from demograsp.errors import DemoGraspError, InputError
    from teacher import pipeline
    from teacher.config import TeacherConfig
    from teacher.frames import load_frames

    base = TeacherConfig()
    if args.refine_rounds is None:
        rounds = [base.fusion.refine_rounds]
    else:
        try:
            rounds = [int(r) for r in args.refine_rounds.split(",")]
        except ValueError:
            parser.error(f"--refine-rounds {args.refine_rounds!r}: a comma list of whole numbers, e.g. 0,2")
    configs = []
    for r in rounds:
        try:
            fusion = type(base.fusion).model_validate({**base.fusion.model_dump(), "refine_rounds": r})
        except ValidationError as exc:
            parser.error(f"--refine-rounds {r}: {exc.errors()[0]['msg']}")
        configs.append(("", base.model_copy(update={"fusion": fusion})))
    for text in args.variant:
        settings = {}
        for pair in text.split():
            key, _, value = pair.partition("=")
            if key not in type(base.fusion).model_fields:
                parser.error(f"--variant {pair!r}: KEY=VALUE with KEY a [teacher.fusion] setting")
            if not value:
                parser.error(f"--variant {pair!r}: no value after '=' (JSON: true, 3, 0.5, [1, 2])")
            try:
                settings[key] = json.loads(value)
            except json.JSONDecodeError:
                parser.error(f"--variant {pair!r}: the value is not JSON (true, 3, 0.5, [1, 2])")
        try:
            fusion = type(base.fusion).model_validate({**base.fusion.model_dump(), **settings})
        except ValidationError as exc:
            parser.error(f"--variant {text!r}: {exc.errors()[0]['msg']}")
        configs.append((text, base.model_copy(update={"fusion": fusion})))
    config = base
    rows = []
    for demo in args.demos:
        try:
            frames = load_frames(demo, False)
            _, gt = read_demo_folder(demo).gt()
        except DemoGraspError as exc:
            print(f"tracking_bench: {demo}: {exc} (a folder of `demograsp sim record-demo`, with gt/)", file=sys.stderr)
            return 2
        if "T_camera_object" not in gt:
            print(
                f"tracking_bench: {demo}: no ground truth (gt/); record it with `demograsp sim record-demo`",
                file=sys.stderr,
            )
            return 2
        labels = pipeline._labels(frames, config, _Quiet())[0]
        for run, (variant, cfg) in ((run, c) for run in range(args.runs) for c in configs):
            row = {"demo": demo.name, "run": run, "refine_rounds": cfg.fusion.refine_rounds, "variant": variant}
            try:
                with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                    fusion = pipeline._fuse(frames, labels, cfg)
                row.update(errors(fusion.track, gt["T_camera_object"]))
                row["fusion_timings_s"] = dict(fusion.timings_s)
            except InputError as exc:
                row["refused"] = str(exc)
            rows.append(row)
            label = f"{demo.name:>24} run {run} refine {row['refine_rounds']}" + (f" [{variant}]" if variant else "")
            if "refused" in row:
                print(f"{label}: refused: {row['refused']}", flush=True)
            else:
                print(
                    f"{label}: {row['frames_used']} frames, "
                    f"rotation RMS/max "
                    f"{row['rot_rms_deg']:.2f}/{row['rot_max_deg']:.1f} deg, translation RMS/max "
                    f"{row['trans_rms_mm']:.1f}/{row['trans_max_mm']:.1f} mm, "
                    f"{row['frames_over_5_deg']} frames over 5 deg, {row['hand_frames']} tracked by the hand, "
                    f"{row['loop_edges']} loop edges, loop closure {fusion.timings_s.get('loop_closure', 0):.1f} s",
                    flush=True,
                )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    report = {
        "benchmark": "tracking",
        "runs": args.runs,
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "rows": rows,
    }
    args.json.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
