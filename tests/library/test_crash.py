"""Crash safety and concurrency with real processes: SIGKILL at random points, two writers at once."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from library.store import Library

WRITER = Path(__file__).with_name("writer_proc.py")
REPO = Path(__file__).resolve().parents[2]


def _writer(root: Path, tag: str, count: int, seed: int, shared: str = "shared") -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, str(WRITER), str(root), tag, str(count), str(seed), shared],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)


def _check_whole(root: Path) -> dict[int, str]:
    """Open (recovering), verify every hash and version, and decode the head in full.

    ``verify`` checks that every blob of every version is present and intact; decoding the
    head on top shows the records are usable. Returns number -> hash of every version.
    """
    with Library(root) as lib:
        report = lib.verify()
        assert report.ok, [str(p) for p in report.problems]
        log = lib.log()
        assert [v.number for v in log] == list(range(len(log)))  # no gap, no half version
        view = lib.checkout()
        assert len(view) == log[-1].n_records
        assert all(record.grasps for record in view.records())
        assert not list(lib.blobs.tmp_dir.glob("*.tmp"))  # recovery removed the dead writer's temp files
        return {v.number: v.hash for v in log}


def _kill_trials(root: Path, trials: int, seed: int) -> int:
    rng = random.Random(seed)
    kills_mid_write = 0
    for trial in range(trials):
        proc = _writer(root, f"t{trial}", 0, seed * 1000 + trial, shared=f"shared{trial // 40}")
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        time.sleep(rng.uniform(0.0, 0.12))
        proc.send_signal(signal.SIGKILL)
        out, _ = proc.communicate()
        assert proc.returncode == -signal.SIGKILL
        reported = [line.split() for line in out.splitlines() if line.startswith("committed")]
        temp_left = any((root / "tmp").glob("*.tmp"))
        versions = _check_whole(root)
        for _, number, vhash in reported:  # a commit the writer saw returned survives the kill
            assert versions[int(number)] == vhash
        with Library(root) as lib:
            orphans, _ = lib.gc(grace_s=0)  # blobs of the add that the kill interrupted
        kills_mid_write += bool(temp_left or orphans)
    return kills_mid_write


def test_sigkill_at_random_points_never_leaves_a_partial_version(tmp_path):
    # Most kills land inside an add (blobs half written, or written but not committed).
    assert _kill_trials(tmp_path / "lib", trials=50, seed=1) >= 10


@pytest.mark.slow
@pytest.mark.timeout(1800)  # about 8 minutes on 2 cores: every trial re-verifies the growing library
def test_sigkill_many_trials(tmp_path):
    assert _kill_trials(tmp_path / "lib", trials=300, seed=2) >= 60


def test_two_concurrent_writers_both_land_without_lost_updates(tmp_path):
    root = tmp_path / "fresh"  # both processes also race to create the library
    n = 9  # per writer: 6 new objects + 3 grasps merged into "shared"
    procs = [_writer(root, tag, n, seed) for tag, seed in (("a", 11), ("b", 22))]
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    numbers = [int(line.split()[1]) for out, _ in outs for line in out.splitlines() if line.startswith("committed")]
    versions = _check_whole(root)
    with Library(root) as lib:
        names = {r.name for r in lib.list()}
        assert {f"{t}_{i}" for t in "ab" for i in range(n) if i % 3 != 2} <= names
        shared = lib.get("shared")
        # The first merge into "shared" creates it (add); every other one must add its grasp.
        assert len(shared.grasps) == 2 * (n // 3)
        assert len(set(numbers)) == len(numbers) == 2 * n  # distinct versions, none lost
        assert max(versions) == 2 * n
