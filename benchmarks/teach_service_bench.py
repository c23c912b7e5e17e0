"""Teaching over zenoh against teaching locally: the same demonstration, wall time end to end.

Usage: python benchmarks/teach_service_bench.py [--demo DIR | --frames 300] [--runs 2]
       [--json out/teach_service_bench.json]

Local: ``demograsp teach DIR --name X --library LIB --json`` as a process (reading the folder,
teaching, committing). Remote: ``demograsp teacher serve --library LIB`` runs (started once,
listening on loopback) and ``demograsp teach DIR --remote --connect ... --json`` uploads the
folder in chunks and waits for the result, as a process. Both write a fresh library each run.
Runs alternate (local, remote, local, ...) so a machine's drift hits both alike. Prints the
medians, the overhead and the upload size.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "demograsp.cli"]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _timed(cmd: list[str]) -> tuple[float, dict]:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:5])} failed: {done.stderr.strip().splitlines()[-1:]}")
    return seconds, json.loads(done.stdout)


def _start(argv: list[str], marker: str) -> subprocess.Popen:
    proc = subprocess.Popen(CLI + argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    while line and marker not in line:
        line = proc.stdout.readline()
    if marker not in line:
        raise SystemExit(f"{argv[0]} {argv[1]} did not start")
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    return proc


def pickup(demo: Path, work: Path, scenes: int = 3) -> dict:
    """Library, grasper and teacher services running: teach ``demo`` as "mug" over zenoh, then ask
    the grasper about head-camera frames of the mug until it returns grasps for it; the time from
    the teach reply to that first grasp."""
    from demograsp import keys
    from demograsp.protocol import GraspResult
    from demograsp.transport import make_zenoh_config, open_session
    from sim.world.world import SimWorld, WorldConfig
    from teacher.remote import upload_and_teach

    endpoint = f"tcp/127.0.0.1:{_port()}"
    common = ["--no-multicast", "--namespace", "pickup"]
    frames = []
    for seed in range(scenes):
        with SimWorld.create(WorldConfig(objects=["mug"], seed=seed, area=1)) as world:
            frames.append(world.capture().to_bytes())
    procs = [_start(["library", "serve", "--library", str(work / "lib"), "--listen", endpoint, *common], "serving")]
    try:
        procs.append(_start(["grasper", "serve", "--connect", endpoint, "--cache", str(work / "g"), *common], "ready"))
        procs.append(
            _start(
                ["teacher", "serve", "--connect", endpoint, "--cache", str(work / "t")]
                + ["--work-dir", str(work / "up"), *common],
                "ready",
            )
        )
        with open_session(make_zenoh_config(connect=[endpoint], multicast=False)) as session:
            summary = upload_and_teach(demo, "mug", session, "pickup", show=False)
            replied = time.perf_counter()
            asked = 0
            while time.perf_counter() - replied < 120:
                frame = frames[asked % len(frames)]
                asked += 1
                replies = list(session.get(keys.grasp_query("pickup"), payload=frame, timeout=30))
                if replies and replies[0].ok is not None:
                    result = GraspResult.from_bytes(replies[0].ok.payload.to_bytes())
                    if any(o.name == "mug" for o in result.objects):
                        return {"version": summary["version"], "seconds": time.perf_counter() - replied, "asked": asked}
                time.sleep(0.05)
            return {"version": summary["version"], "seconds": None, "asked": asked}
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", type=Path, default=None, help="a demonstration folder (default: record one)")
    parser.add_argument("--frames", type=int, default=300, help="frames of the recorded demonstration")
    parser.add_argument("--runs", type=int, default=2, help="runs of each (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "teach_service_bench.json")
    parser.add_argument(
        "--pickup",
        action="store_true",
        help="instead: with library, grasper and teacher services running, the time from the teach reply "
        "to the grasper's first grasp for the new object (the demonstration must be of the mug)",
    )
    args = parser.parse_args()
    if args.pickup:
        if args.demo is None:
            parser.error("--pickup needs --demo DIR (a demonstration of the mug)")
        with tempfile.TemporaryDirectory(prefix="pickup_") as tmp:
            out = pickup(args.demo, Path(tmp))
        seconds = "never (120 s)" if out["seconds"] is None else f"{out['seconds']:.2f} s"
        asks = out["asked"]
        print(f"taught version {out['version']}; first grasp for it {seconds} after the teach reply ({asks} asks)")
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.with_name("teach_pickup.json").write_text(json.dumps(out, indent=2))
        return 0

    work = Path(tempfile.mkdtemp(prefix="teach_service_bench_"))
    demo = args.demo
    if demo is None:
        demo = work / "demo"
        subprocess.run(
            CLI
            + ["sim", "record-demo", "--object", "mug", "--grasp", "side", "--frames", str(args.frames)]
            + ["--seed", "0", "--out", str(demo), "--quiet"],
            check=True,
            capture_output=True,
        )
    upload_bytes = (
        sum(p.stat().st_size for sub in ("color", "depth") for p in (demo / sub).glob("*.png"))
        + (demo / "intrinsic.json").stat().st_size
    )
    endpoint = f"tcp/127.0.0.1:{_port()}"
    served = work / "served_lib"
    teacher = subprocess.Popen(
        CLI
        + ["teacher", "serve", "--library", str(served), "--work-dir", str(work / "uploads")]
        + ["--listen", endpoint, "--no-multicast", "--namespace", "bench"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = teacher.stdout.readline()
    while line and "teacher: ready" not in line:
        line = teacher.stdout.readline()
    threading.Thread(target=teacher.stdout.read, daemon=True).start()
    local, remote = [], []
    try:
        for k in range(args.runs):
            lib = work / f"local_lib_{k}"
            seconds, summary = _timed(CLI + ["teach", str(demo), "--name", f"mug{k}", "--library", str(lib), "--json"])
            local.append({"s": seconds, "teach_stages_s": sum(summary["timings_s"].values())})
            print(f"local  run {k}: {seconds:.1f} s", file=sys.stderr)
            seconds, summary = _timed(
                CLI
                + ["teach", str(demo), "--name", f"mug{k}", "--remote", "--connect", endpoint]
                + ["--no-multicast", "--namespace", "bench", "--json", "--quiet"]
            )
            remote.append({"s": seconds, "teach_stages_s": sum(summary["timings_s"].values())})
            print(f"remote run {k}: {seconds:.1f} s", file=sys.stderr)
    finally:
        teacher.terminate()
        teacher.wait(timeout=30)
    med_local = statistics.median(r["s"] for r in local)
    med_remote = statistics.median(r["s"] for r in remote)
    report = {
        "benchmark": "teach over zenoh vs local",
        "demo": str(demo),
        "frames": len(list((demo / "color").glob("*.png"))),
        "upload_mb": round(upload_bytes / 1e6, 1),
        "runs": args.runs,
        "local_s": local,
        "remote_s": remote,
        "median_local_s": round(med_local, 2),
        "median_remote_s": round(med_remote, 2),
        "overhead_s": round(med_remote - med_local, 2),
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2))
    print(
        f"{report['frames']} frames, {report['upload_mb']} MB: local {med_local:.1f} s, remote {med_remote:.1f} s "
        f"(median of {args.runs}; overhead {med_remote - med_local:+.1f} s)"
    )
    print(f"wrote {args.json}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
