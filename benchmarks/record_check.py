"""Taught records against their demonstrations' ground truth: how far the taught grasp is from the demonstrated one.

Usage: python benchmarks/record_check.py --library LIB DEMO_DIR [DEMO_DIR ...] [--object-dir DIR] [--json FILE]

For each simulated demonstration folder (``sim record-demo``; it must hold gt/), the record
named after its object (gt/info.json ``object_name``) is read from the library's head
version, its fitted hand's keypoints are taken into the demonstration camera's frame with
the record's ``T_camera0_object`` (the camera frame of ``provenance.model_frame_index``),
and the paper's HSR mapping is applied to them and to the gt keypoints of that frame. Reported:
pinch point distance (mm), approach angle (degrees), taught opening (mm), thumb and index
tip errors (mm), the share of fused object points removed as hand
(``quality.object_points_on_hand``) and the demonstration's turn (``provenance.turn_deg``).
With the object's true mesh (the simulator's; ``--object-dir`` for the YCB ones), the record's
surface against it, in the object frame: the share of the record's points over 1 cm from the
true surface (``wrong_pct``: hand or background fused as object) and the share of the true
surface within 5 mm of a record point (``covered_pct``).

This reads ground truth, so it is a benchmark, never part of teaching. Teaching the same
folder several times into fresh libraries and checking each shows how repeatable teaching is.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def surface(record, T_object_record: np.ndarray, name: str, object_dirs) -> dict:
    """The record's points against the true mesh: % over 1 cm off, % of the true surface within 5 mm."""
    from scipy.spatial import cKDTree

    from sim.world.objects import object_mesh, resolve_object

    mesh = object_mesh(resolve_object(name, object_dirs))
    truth = np.asarray(mesh.sample(20000, seed=0))
    points = np.asarray(record.geometry.points_m, dtype=float) @ T_object_record[:3, :3].T + T_object_record[:3, 3]
    off = cKDTree(truth).query(points)[0]
    near = cKDTree(points).query(truth)[0]
    return {"wrong_pct": 100.0 * float(np.mean(off > 0.01)), "covered_pct": 100.0 * float(np.mean(near < 0.005))}


def check(library, demo: Path, object_dirs=()) -> dict:
    from demograsp.demo_folder import read_demo_folder
    from demograsp.errors import InputError
    from demograsp.hsr.hand_mapping import INDEX_TIP, THUMB_TIP, hsr_grasp_from_keypoints

    info = demo / "gt" / "info.json"
    if not info.is_file():
        raise InputError(f"{demo}: no gt/info.json; give simulated demonstration folders (`demograsp sim record-demo`)")
    folder = read_demo_folder(demo)
    _, gt = folder.gt()
    name = json.loads(info.read_text())["object_name"]
    record = library.get(name)
    if record.T_camera0_object is None:
        raise InputError(f"{demo}: record {name!r} has no T_camera0_object (not taught by `demograsp teach`)")
    first = int(record.provenance.get("model_frame_index", 0))
    T = np.asarray(record.T_camera0_object, dtype=float).reshape(4, 4)
    grasp = record.grasps[0]
    taught = grasp.hand.keypoints_m @ T[:3, :3].T + T[:3, 3]
    truth = np.asarray(gt["keypoints_camera"][first], dtype=float)
    ours, theirs = hsr_grasp_from_keypoints(taught), hsr_grasp_from_keypoints(truth)
    approach = float(np.degrees(np.arccos(np.clip(ours.approach @ theirs.approach, -1.0, 1.0))))
    return {
        "demo": demo.name,
        "object": name,
        "pinch_mm": 1000 * float(np.linalg.norm(ours.grasp_point - theirs.grasp_point)),
        "approach_deg": approach,
        "opening_mm": 1000 * float(grasp.opening_m),
        "thumb_tip_mm": 1000 * float(np.linalg.norm(taught[THUMB_TIP] - truth[THUMB_TIP])),
        "index_tip_mm": 1000 * float(np.linalg.norm(taught[INDEX_TIP] - truth[INDEX_TIP])),
        "object_points_on_hand": record.quality.get("object_points_on_hand"),
        "turn_deg": record.provenance.get("turn_deg"),
        **surface(record, np.linalg.inv(np.asarray(gt["T_camera_object"][first], dtype=float)) @ T, name, object_dirs),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("demos", type=Path, nargs="+", help="simulated demonstration folders (with gt/)")
    parser.add_argument("--library", type=Path, required=True, help="the library the demonstrations were taught into")
    parser.add_argument(
        "--object-dir", type=Path, help="YCB object folder (default: ../shared/objects/ycb when present)"
    )
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args(argv)
    from demograsp.errors import DemoGraspError
    from demograsp.paths import ycb_dir
    from library.store import Library

    object_dir = args.object_dir or ycb_dir()
    try:
        library = Library(args.library, create=False)
        rows = [check(library, demo, [object_dir] if object_dir else []) for demo in args.demos]
    except (DemoGraspError, OSError, KeyError, ValueError) as error:
        print(f"record_check: {error}", file=sys.stderr)
        return 2
    head = ("pinch mm", "approach", "opening", "thumb", "index", "on hand", "wrong %", "covered %")
    print(f"{'demonstration':44s} " + " ".join(f"{h:>8s}" for h in head))
    for r in rows:
        on_hand = r["object_points_on_hand"]
        print(
            f"{r['demo']:44s} {r['pinch_mm']:8.1f} {r['approach_deg']:8.1f} {r['opening_mm']:8.1f} "
            f"{r['thumb_tip_mm']:8.1f} {r['index_tip_mm']:8.1f} {'' if on_hand is None else f'{on_hand:8.3f}':>8s} "
            f"{r['wrong_pct']:8.1f} {r['covered_pct']:8.1f}"
        )
    for key in ("wrong_pct", "covered_pct"):
        print(f"median {key}: {np.median([r[key] for r in rows]):.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
