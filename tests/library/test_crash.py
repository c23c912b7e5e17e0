"""Crash safety and concurrency with real processes: SIGKILL at random points, two writers at once."""

from __future__ import annotations

import os
import random
import signal
import statistics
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
    return subprocess.Popen(
        [sys.executable, str(WRITER), str(root), tag, str(count), str(seed), shared],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )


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


def _add_duration_s(root: Path) -> float:
    """How long one ``Library.add`` of the writer takes on this machine (median of 6, in a scratch library)."""
    proc = _writer(root, "cal", 6, seed=99)
    durations, start = [], None
    for line in proc.stdout:
        now = time.perf_counter()
        if line.startswith("adding"):
            start = now
        elif line.startswith("committed"):
            durations.append(now - start)
    assert proc.wait() == 0 and len(durations) == 6, proc.stderr.read()
    return statistics.median(durations)


def _kill_inside_an_add(proc: subprocess.Popen, rng: random.Random, add_s: float) -> list[str]:
    """SIGKILL the writer at a random moment of its first, second or third add; returns all its output lines.

    The third add merges a grasp into the shared object, so kills also land inside the
    read-merge-write of an update. The window is the measured add duration (and a little
    beyond: a commit that returned but was not yet reported must survive too).
    """
    lines, target, seen = [], rng.randrange(3), 0
    while True:
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        lines.append(line)
        if line.startswith("adding"):
            if seen == target:
                break
            seen += 1
    time.sleep(rng.uniform(0.0, 1.2 * add_s))
    proc.send_signal(signal.SIGKILL)
    out, _ = proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    return lines + out.splitlines()


def _kill_trials(root: Path, min_trials: int, min_mid_write: int, max_trials: int, seed: int) -> tuple[int, int]:
    """Kill writers inside adds until ``min_trials`` kills, of which ``min_mid_write`` landed mid-write.

    A kill is mid-write when it left evidence of an unfinished add: a temp file (inside a blob
    write) or orphan blobs (written, never committed). Kill moments are drawn inside the add
    duration measured first, and trials continue (up to ``max_trials``) until enough of them
    landed mid-write, so the test proves the same thing on a fast machine and a slow one.
    Returns (trials, kills mid-write).
    """
    rng = random.Random(seed)
    add_s = _add_duration_s(root.parent / f"{root.name}-calibration")
    trials = kills_mid_write = 0
    while trials < min_trials or (kills_mid_write < min_mid_write and trials < max_trials):
        proc = _writer(root, f"t{trials}", 0, seed * 1000 + trials, shared=f"shared{trials // 40}")
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        lines = _kill_inside_an_add(proc, rng, add_s)
        reported = [line.split() for line in lines if line.startswith("committed")]
        temp_left = any((root / "tmp").glob("*.tmp"))
        versions = _check_whole(root)
        for _, number, vhash in reported:  # a commit the writer saw returned survives the kill
            assert versions[int(number)] == vhash
        with Library(root) as lib:
            orphans, _ = lib.gc(grace_s=0)  # blobs of the add that the kill interrupted
        kills_mid_write += bool(temp_left or orphans)
        trials += 1
    return trials, kills_mid_write


def test_sigkill_at_random_points_never_leaves_a_partial_version(tmp_path):
    trials, mid_write = _kill_trials(tmp_path / "lib", min_trials=50, min_mid_write=10, max_trials=200, seed=1)
    assert mid_write >= 10, f"only {mid_write} of {trials} kills landed inside an add's writes"


@pytest.mark.slow
@pytest.mark.timeout(1800)  # about 8 minutes on 2 cores: every trial re-verifies the growing library
def test_sigkill_many_trials(tmp_path):
    trials, mid_write = _kill_trials(tmp_path / "lib", min_trials=300, min_mid_write=60, max_trials=900, seed=2)
    assert mid_write >= 60, f"only {mid_write} of {trials} kills landed inside an add's writes"


def test_two_concurrent_writers_both_land_without_lost_updates(tmp_path):
    root = tmp_path / "fresh"  # both processes also race to create the library
    n = 9  # per writer: 6 new objects + 3 grasps merged into "shared"
    procs = [_writer(root, tag, n, seed) for tag, seed in (("a", 11), ("b", 22))]
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (_, err) in zip(procs, outs):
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
