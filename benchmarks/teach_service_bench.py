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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", type=Path, default=None, help="a demonstration folder (default: record one)")
    parser.add_argument("--frames", type=int, default=300, help="frames of the recorded demonstration")
    parser.add_argument("--runs", type=int, default=2, help="runs of each (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=ROOT / "out" / "teach_service_bench.json")
    args = parser.parse_args()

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
