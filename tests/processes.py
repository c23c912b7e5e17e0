"""Whether processes still run, for the tests that stop services and demos (signal 0 probes)."""

from __future__ import annotations

import os
import time


def running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def group_running(pgid: int) -> bool:
    """Whether any process of process group ``pgid`` still runs."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def still_running(pids: list[int], within_s: float = 15.0, group: bool = False) -> list[int]:
    """The pids (process groups with ``group``) still running after waiting up to ``within_s``."""
    probe = group_running if group else running
    deadline = time.monotonic() + within_s
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if probe(p)]
        if alive:
            time.sleep(0.2)
    return alive
