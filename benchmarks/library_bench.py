"""Library benchmark: a library of N synthetic records (default 1,000).

Measures, as medians of several runs: ``list`` of the head (open + query), opening a
version (open + manifest + every record document), loading every record in full, one
``add`` (storage part only: encoding, durable blob writes and the catalog commit, on the
full library), the ``demograsp library list`` command end to end, ``verify``, and the
disk used per record. Then, over real zenoh on loopback, the rate of ``records/<name>``
queries answered by ``demograsp library serve`` (a subprocess) for libraries of 200 and
1,000 records: one client, one query at a time, random names (seeded). Records are
synthetic (box mesh, N points with normals, PPF-like feature arrays, a 32-d descriptor,
hand mesh + 21 keypoints, a 32x32 PNG), seeded.

Usage: python benchmarks/library_bench.py [--records 1000] [--points 2000] [--runs 7]
       [--dir DIR] [--json out/library_bench.json] [--query-sizes 200,1000] [--queries 1000]
       [--queries-only]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from library.manifest import SHARD_COUNT, ManifestRoot
from library.record_codec import encode_record
from library.store import Library
from library.synthetic import synthetic_record

TARGETS_S = {"list": 0.100, "open_version": 1.0, "add_storage": 0.5}


def _median_s(fn, runs: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def _machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "sqlite": sqlite3.sqlite_version,
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _query_rate(root: Path, names: list[str], queries: int, seed: int) -> float:
    """records/<name> queries answered per second by `demograsp library serve` on ``root``, one at a time."""
    import zenoh

    from demograsp.transport import make_zenoh_config
    from library.keys import LibraryKeys

    port, keys = _free_port(), LibraryKeys("bench")
    repo = Path(__file__).resolve().parents[1]
    service = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "demograsp.cli",
            "library",
            "serve",
            "--library",
            str(root),
            "--namespace",
            "bench",
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--no-multicast",
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=repo,
        env={**os.environ, "PYTHONPATH": str(repo)},
    )
    try:
        assert "serving version" in service.stdout.readline()
        conf = make_zenoh_config(connect=[f"tcp/127.0.0.1:{port}"], multicast=False)
        with zenoh.open(conf) as session:
            rng = random.Random(seed)
            ask = lambda: [r for r in session.get(keys.record(rng.choice(names)), timeout=10) if r.ok]  # noqa: E731
            deadline = time.monotonic() + 20
            while not ask():  # the route to the service may need a moment
                assert time.monotonic() < deadline, "no answer from the library service"
                time.sleep(0.1)
            for _ in range(min(100, queries)):  # warm-up (caches, connections)
                ask()
            t = time.perf_counter()
            for _ in range(queries):
                assert ask(), "a records/<name> query got no answer"
            return queries / (time.perf_counter() - t)
    finally:
        service.terminate()
        service.wait(timeout=20)


def record_query_rates(sizes: list[int], queries: int, workdir: Path) -> dict[int, float]:
    """Queries/s of records/<name> for a library of each size (small synthetic records, seeded)."""
    rates = {}
    for n in sizes:
        root = workdir / f"query_lib_{n}"
        with Library(root, durable=False) as lib:  # throwaway: the figure is about reads
            for i in range(lib.head().n_records, n):
                lib.add(synthetic_record(f"obj_{i:05d}", seed=i, n_points=200))
        rates[n] = _query_rate(root, [f"obj_{i:05d}" for i in range(n)], queries, seed=n)
    return rates


def _print_query_rates(rates: dict[int, float], queries: int) -> None:
    print(
        f"\nrecords/<name> over zenoh (tcp loopback, `demograsp library serve` subprocess, {queries} sequential "
        "queries, random names):"
    )
    for n, rate in rates.items():
        print(f"  library of {n:>6} records: {rate:8.0f} queries/s")


def _queries_only(args) -> int:
    workdir = args.dir or Path(tempfile.mkdtemp(prefix="library_bench_"))
    rates = record_query_rates(args.query_sizes, args.queries, workdir)
    m = _machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}")
    _print_query_rates(rates, args.queries)
    out = {
        "benchmark": "library-record-queries",
        "machine": m,
        "queries": args.queries,
        "record_queries_per_s": {str(n): r for n, r in rates.items()},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.json}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=1000)
    parser.add_argument("--points", type=int, default=2000, help="points per record cloud")
    parser.add_argument("--runs", type=int, default=7, help="runs per timed operation (median reported)")
    parser.add_argument("--dir", type=Path, default=None, help="where to build the library (default: a temp dir)")
    parser.add_argument("--json", type=Path, default=Path("out/library_bench.json"), help="where to write JSON")
    parser.add_argument(
        "--query-sizes",
        type=lambda t: [int(x) for x in t.split(",")],
        default=[200, 1000],
        help="library sizes for the records/<name> query rate (default: 200,1000)",
    )
    parser.add_argument("--queries", type=int, default=1000, help="timed records/<name> queries per size")
    parser.add_argument("--queries-only", action="store_true", help="only the records/<name> query rate")
    args = parser.parse_args()
    if args.queries_only:
        return _queries_only(args)

    root = (args.dir or Path(tempfile.mkdtemp(prefix="library_bench_"))) / "lib"
    lib = Library(root)
    disk0 = lib.disk_bytes()
    fill_add_s, logical = [], 0
    t_fill = time.perf_counter()
    for i in range(args.records):
        record = synthetic_record(f"obj_{i:05d}", seed=i, n_points=args.points, n_grasps=1 + i % 3)
        logical += encode_record(record).total_bytes
        t = time.perf_counter()
        lib.add(record)
        fill_add_s.append(time.perf_counter() - t)
    fill_s = time.perf_counter() - t_fill
    disk = lib.disk_bytes() - disk0
    # Every version's root plus every distinct shard blob (shared by the versions that did not touch it).
    roots = [ManifestRoot.from_bytes(lib.blobs.get(v.hash)) for v in lib.log()]
    shard_blobs = {h for r in roots for h in r.shard_hashes()}
    manifest_bytes = sum(lib.blobs.size(r.hash) for r in roots) + sum(lib.blobs.size(h) for h in shard_blobs)
    allocated = sum(f.stat().st_blocks * 512 for f in root.rglob("*") if f.is_file())  # as `du` counts
    lib.close()

    def open_and_list():
        with Library(root, create=False) as lb:
            assert len(lb.list()) == args.records

    def open_version():
        with Library(root, create=False) as lb:
            view = lb.checkout()
            docs = [view.document(n) for n in view.names()]
            assert len(docs) == args.records

    def load_all():
        with Library(root, create=False) as lb:
            assert sum(1 for _ in lb.checkout().records()) == args.records

    extra = iter(range(10**6))

    def add_one():
        k = next(extra)
        rec = synthetic_record(f"extra_{k:05d}", seed=10**6 + k, n_points=args.points, n_grasps=2)
        t = time.perf_counter()
        lb.add(rec)
        add_times.append(time.perf_counter() - t)

    results = {}
    results["list"] = _median_s(open_and_list, args.runs)
    results["open_version"] = _median_s(open_version, args.runs)
    results["load_all_records"] = _median_s(load_all, max(3, args.runs // 2))
    add_times: list[float] = []
    with Library(root) as lb:
        for _ in range(args.runs):
            add_one()
        results["add_storage"] = (statistics.median(add_times), add_times)
        t = time.perf_counter()
        report = lb.verify()
        results["verify"] = (time.perf_counter() - t, [])
        assert report.ok
    cli = [sys.executable, "-m", "demograsp.cli", "library", "list", "--library", str(root), "--json"]
    results["cli_list_process"] = _median_s(lambda: subprocess.run(cli, capture_output=True, check=True), 3)
    query_rates = record_query_rates(args.query_sizes, args.queries, root.parent)

    per_record_disk = disk / args.records
    rows = [
        ("list head (open + query)", results["list"][0], TARGETS_S["list"]),
        ("open a version (manifest + all record documents)", results["open_version"][0], TARGETS_S["open_version"]),
        ("load every record in full (decode, hash-checked)", results["load_all_records"][0], None),
        (
            f"add one record, storage part (library of {args.records})",
            results["add_storage"][0],
            TARGETS_S["add_storage"],
        ),
        ("fill: add, median over the first N adds", statistics.median(fill_add_s), None),
        ("`demograsp library list --json` process", results["cli_list_process"][0], None),
        ("verify every hash (whole library)", results["verify"][0], None),
    ]
    m = _machine()
    print(
        f"library benchmark: {args.records} synthetic records, {args.points} points each, "
        f"median of {args.runs} runs; seeds 0..{args.records - 1}"
    )
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}, SQLite {m['sqlite']}")
    print(f"library at {root} (filled in {fill_s:.1f} s)\n")
    print(f"{'operation':<60}{'median':>12}{'target':>10}  ok")
    for name, value, target in rows:
        ok = "" if target is None else ("yes" if value < target else "NO")
        tgt = "" if target is None else f"< {target * 1000:.0f} ms"
        print(f"{name:<60}{value * 1000:>9.1f} ms{tgt:>10}  {ok}")
    print(
        f"\ndisk used: {disk / 1e6:.1f} MB for {args.records} records = {per_record_disk / 1024:.1f} KiB per record "
        f"(record content {logical / args.records / 1024:.1f} KiB; version manifests "
        f"{manifest_bytes / args.records / 1024:.1f} KiB: one add = one version = a root listing {SHARD_COUNT} shard "
        f"hashes + the one shard it touched; rest: catalog)\n"
        f"allocated on this file system (du): {allocated / args.records / 1024:.1f} KiB per record "
        "(each blob rounds up to whole file-system blocks)"
    )
    _print_query_rates(query_rates, args.queries)
    out = {
        "benchmark": "library",
        "records": args.records,
        "points_per_record": args.points,
        "runs": args.runs,
        "machine": m,
        "targets_s": TARGETS_S,
        "median_s": {k: v[0] for k, v in results.items()},
        "all_runs_s": {k: v[1] for k, v in results.items()},
        "fill_add_median_s": statistics.median(fill_add_s),
        "fill_total_s": fill_s,
        "disk_bytes": disk,
        "disk_bytes_per_record": per_record_disk,
        "manifest_bytes": manifest_bytes,
        "manifest_bytes_per_record": manifest_bytes / args.records,
        "manifest_shards": SHARD_COUNT,
        "allocated_bytes_per_record": allocated / args.records,
        "record_bytes_per_record": logical / args.records,
        "library_dir": str(root),
        "record_queries": args.queries,
        "record_queries_per_s": {str(n): r for n, r in query_rates.items()},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
