"""Hand fit on what the teacher saw: fit again, with other settings and seeds, the hand surface each teaching fused.

Usage: python benchmarks/hand_fit_taught_bench.py DEMO_DIR [DEMO_DIR ...] [--work DIR]
       [--seeds 0,1,2] [--set '{"keep": 8}'] [--from-truth] [--json out/hand_fit_taught_bench.json]
       python benchmarks/hand_fit_taught_bench.py --validation-shapes --work DIR [...]

Each demonstration folder (simulated: it needs gt/) is taught once, as ``demograsp teach``
would (segmenter masks, fusion), and what its hand fit saw (``TeachResult.hand_observation``:
fused hand and object surface, keyframe masks) is kept in ``--work`` (one pickle per folder,
reused when present: teaching is not repeatable, so the comparisons below are on the same
inputs). Then ``fit_hand`` runs on it with the shipped settings changed by ``--set`` (JSON of
``[teacher.hand_fit]`` fields), once per subsampling seed of ``--seeds``. Errors against
gt/frames.npz ``keypoints_camera`` of the model frame's camera frame: thumb tip, index tip,
wrist, mean of 21 (mm), and the fit's final loss. The summary counts the demonstrations with
all three within 10 mm (issue 7's target) per seed, and for the lowest loss over the seeds.

``--from-truth`` also runs the fit's fine stage started at the ground-truth hand (pose,
joints, the demonstrator's hand length and finger factors): a lower loss there than the fit's
means the search missed that minimum; a start that drifts off means the objective prefers
another hand.

``--validation-shapes`` first records demonstrations of shapes of the training split's
VALIDATION subset (teacher/data/split.json: pybullet_data random_urdfs and generated boxes;
never evaluation objects) into ``--work``, so that settings can be chosen on shapes that are
not evaluated: ``--count`` shapes (default 8), side and top grasps, seeds from 50.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

KEYS = {"wrist": 0, "thumb_tip": 4, "index_tip": 8}


def _validation_objects(work: Path, count: int) -> tuple[Path, list[str]]:
    """URDF folders of ``count`` validation shapes (random_urdfs of hand size, then boxes) under
    ``work/objects``, and their names in that order.
    """
    import pybullet_data
    import trimesh

    split = json.loads((ROOT / "teacher" / "data" / "split.json").read_text())
    val = [s for s in split["shapes"] if s["subset"] == "val"]
    meshes = [s for s in val if s["kind"] == "random_urdf" and 0.06 <= s["longest_side_m"] <= 0.16]
    boxes = [s for s in val if s["kind"] == "box"]
    picks = meshes[: count - count * 3 // 8] + boxes[: count * 3 // 8]
    rng = np.random.default_rng(7)
    root = Path(pybullet_data.getDataPath())
    out, names = work / "objects", []
    for s in picks:
        name = s["name"].replace("_", "")
        rgba = " ".join(f"{c:.2f}" for c in [*rng.uniform(0.1, 0.95, 3), 1.0])
        if s["kind"] == "box":
            geometry = '<box size="{} {} {}"/>'.format(*s["params_m"])
        else:
            mesh = trimesh.load(root / s["mesh"], force="mesh")
            scale = s["longest_side_m"] / float(np.max(mesh.extents))
            geometry = f'<mesh filename="{root / s["mesh"]}" scale="{scale} {scale} {scale}"/>'
        urdf = (
            f'<robot name="{name}"><link name="base"><inertial><origin xyz="0 0 0"/><mass value="0.1"/>'
            '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>'
            f'<visual><origin xyz="0 0 0"/><geometry>{geometry}</geometry><material name="m">'
            f'<color rgba="{rgba}"/></material></visual><collision><origin xyz="0 0 0"/>'
            f"<geometry>{geometry}</geometry></collision></link></robot>"
        )
        (out / name).mkdir(parents=True, exist_ok=True)
        (out / name / "model.urdf").write_text(urdf)
        names.append(name)
    return out, names


def _record_validation(work: Path, count: int, frames: int) -> list[Path]:
    import subprocess

    objects, names = _validation_objects(work, count)
    demos, seed = [], 50
    for obj in names:
        for grasp in ("side", "top"):
            demo = work / "demos" / f"{obj}_{grasp}_s{seed}"
            seed += 1
            if not (demo / "meta.json").is_file():
                cmd = [sys.executable, "-m", "demograsp.cli", "sim", "record-demo", "--object", obj]
                cmd += ["--object-dir", str(objects), "--grasp", grasp, "--frames", str(frames)]
                cmd += ["--seed", str(seed - 1), "--out", str(demo), "--overwrite", "--quiet"]
                done = subprocess.run(cmd, capture_output=True, text=True)
                if done.returncode != 0:
                    print(f"skipping {demo.name}: {done.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
                    continue
            demos.append(demo)
    return demos


def _observe(demo: Path, work: Path, teacher_config=None) -> dict:
    """The hand fit's input of one teaching of ``demo`` and the truth to compare with (cached)."""
    cache = work / "observations" / f"{demo.name}.pkl"
    if cache.is_file():
        return pickle.loads(cache.read_bytes())
    from demograsp.demo_folder import read_demo_folder
    from teacher.config import TeacherConfig
    from teacher.pipeline import Teacher

    result = Teacher(teacher_config or TeacherConfig()).run(demo, "bench")
    _, gt = read_demo_folder(demo).gt()
    first = int(result.fusion.track.first)
    info = json.loads((demo / "gt" / "info.json").read_text())
    entry = {
        "observation": result.hand_observation,
        "keypoints_gt": gt["keypoints_camera"][first],
        "T_model_hand_gt": gt["T_camera_hand"][first],
        "joint_angles_gt": gt["hand_joint_angles"][first],
        "appearance": info["appearance"],
    }
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_bytes(pickle.dumps(entry))
    return entry


def _errors(keypoints: np.ndarray, truth: np.ndarray) -> dict:
    err = 1000 * np.linalg.norm(keypoints - truth, axis=1)
    return {**{f"{k}_mm": float(err[i]) for k, i in KEYS.items()}, "mean21_mm": float(err.mean())}


def _from_truth(entry: dict, config) -> dict:
    """The fine stage started at the ground-truth hand: its final loss and errors."""
    import torch

    import teacher.hand_fit as hf
    from demograsp.hand import FINGER_NAMES

    observation = entry["observation"]
    problem = hf._Problem.build(*hf._validate(observation, config), observation.silhouettes, config)
    app = entry["appearance"]
    factors = np.array([app["finger_length"][n] for n in FINGER_NAMES])
    scale = app["hand_length_m"] / (problem.length_base_m + factors[2] * problem.length_fingers_m)
    T = entry["T_model_hand_gt"]

    def tensor(a):
        return torch.as_tensor(np.asarray(a, dtype=np.float32))

    hyp = hf._Hypotheses(
        tensor(T[:3, :3])[None],
        tensor(T[:3, 3])[None],
        tensor(entry["joint_angles_gt"])[None],
        tensor([np.log(scale)]),
        tensor(factors)[None],
    )
    samples = (tuple(config.samples_per_capsule), config.samples_per_box_edge)
    sharp = (config.robust_m, config.robust_m)
    at, _ = hf._run_stage(problem, hyp, problem.hand, hf._Stage(0, hf._TERMS, True, samples, 1.0, True, sharp), config)
    robust = (config.robust_start_m, config.robust_m)
    fine = hf._Stage(config.fine_iterations, hf._TERMS, True, samples, config.lr_decay, True, robust)
    loss, _ = hf._run_stage(problem, hyp, problem.hand, fine, config)
    with torch.no_grad():
        keypoints = hyp.state(problem.model).keypoints[0].double().numpy()
    return {"loss_at_truth": float(at[0]), "loss": float(loss[0]), **_errors(keypoints, entry["keypoints_gt"])}


def _cell(f: dict) -> str:
    return f"{f['thumb_tip_mm']:5.1f} {f['index_tip_mm']:5.1f} {f['wrist_mm']:4.1f} L {1e6 * f['loss']:5.2f}"


def _within(row: dict) -> bool:
    return all(row[f"{k}_mm"] <= 10.0 for k in KEYS)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("demos", nargs="*", type=Path, help="simulated demonstration folders (with gt/)")
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "hand_fit_taught", help="observations cache")
    parser.add_argument("--seeds", default="0", help="hand-point subsampling seeds, comma-separated")
    parser.add_argument("--set", default="{}", help="JSON of [teacher.hand_fit] settings to change")
    parser.add_argument(
        "--fusion-set",
        default="{}",
        help="JSON of [teacher.fusion] settings the teachings use (a new --work: observations are cached), "
        "e.g. '{\"refine_rounds\": 0}'",
    )
    parser.add_argument("--from-truth", action="store_true", help="also the fine stage from the true hand")
    parser.add_argument("--validation-shapes", action="store_true", help="record validation-shape demos first")
    parser.add_argument("--count", type=int, default=8, help="validation shapes (--validation-shapes)")
    parser.add_argument("--frames", type=int, default=300, help="frames per recorded demonstration")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "hand_fit_taught_bench.json")
    args = parser.parse_args()

    import torch
    from pydantic import ValidationError

    from demograsp.errors import DemoGraspError
    from sim.commands.evaluate import machine_info
    from teacher.config import TeacherConfig
    from teacher.hand_fit import fit_hand

    try:
        base = TeacherConfig().hand_fit.model_dump()
        base.update(json.loads(args.set))
        config = type(TeacherConfig().hand_fit).model_validate(base)
    except (json.JSONDecodeError, ValidationError) as exc:
        parser.error(f"--set: {exc}")
    try:
        teacher_config = TeacherConfig()
        fusion = teacher_config.fusion.model_dump()
        fusion.update(json.loads(args.fusion_set))
        fusion = type(teacher_config.fusion).model_validate(fusion)
        teacher_config = teacher_config.model_copy(update={"fusion": fusion})
    except (json.JSONDecodeError, ValidationError) as exc:
        parser.error(f"--fusion-set: {exc}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--seeds {args.seeds!r}: give whole numbers, comma-separated, e.g. 0,1,2")
    if not seeds:
        parser.error("--seeds: give at least one seed, e.g. 0")
    if args.validation_shapes and args.count < 1:
        parser.error(f"--count {args.count}: give at least 1 validation shape")
    demos = list(args.demos) + (
        _record_validation(args.work, args.count, args.frames) if args.validation_shapes else []
    )
    if not demos:
        parser.error("give demonstration folders, or --validation-shapes")
    torch.set_num_threads(config.threads)
    rows = []
    missing = [d for d in demos if not (d / "gt" / "frames.npz").is_file()]
    if missing:
        parser.error(
            f"{missing[0]}: no gt/frames.npz; give simulated demonstration folders (demograsp sim record-demo)"
        )
    for demo in demos:
        try:
            entry = _observe(demo, args.work, teacher_config)
        except DemoGraspError as exc:  # a folder the teacher refuses is skipped, and said so
            print(f"skipping {demo}: {exc}", file=sys.stderr)
            continue
        row = {"demo": demo.name, "fits": []}
        for seed in seeds:
            fit = fit_hand(entry["observation"], config.model_copy(update={"seed": seed}))
            row["fits"].append({"seed": seed, "loss": fit.loss, **_errors(fit.keypoints_model, entry["keypoints_gt"])})
        if args.from_truth:
            row["from_truth"] = _from_truth(entry, config)
        rows.append(row)
        line = " | ".join(f"s{f['seed']} {_cell(f)}" for f in row["fits"])
        if args.from_truth:
            line += f" | truth {_cell(row['from_truth'])}"
        print(f"{demo.name[:34]:34s} thumb/index/wrist mm, loss x1e-6: {line}", flush=True)
    if not rows:
        print("no demonstration could be taught", file=sys.stderr)
        return 1
    summary = {f"seed_{s}": sum(_within(r["fits"][k]) for r in rows) for k, s in enumerate(seeds)}
    summary["lowest_loss_of_seeds"] = sum(_within(min(r["fits"], key=lambda f: f["loss"])) for r in rows)
    for key in ("thumb_tip_mm", "index_tip_mm", "wrist_mm", "mean21_mm"):
        summary[f"median_{key}_seed_{seeds[0]}"] = float(np.median([r["fits"][0][key] for r in rows]))
    if args.from_truth:
        summary["search_missed"] = sum(r["from_truth"]["loss"] < min(f["loss"] for f in r["fits"]) for r in rows)
    summary["demonstrations"] = len(rows)
    print("all three keypoints within 10 mm (of", len(rows), "):", json.dumps(summary))
    report = {"benchmark": "hand_fit_taught", "settings": json.loads(args.set), "seeds": seeds, "rows": rows}
    report["summary"], report["machine"] = summary, machine_info()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
