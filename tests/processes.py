"""Whether processes still run, for the tests that stop services and demos (signal 0 probes), and Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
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


def as_a_terminal_job() -> None:
    """``preexec_fn`` of a child that Ctrl-C must reach: SIGINT handled by default, as in a
    terminal's foreground job (a suite started in the background, ``make test &``, inherits
    SIGINT ignored, and an ignored signal stays ignored across exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def ctrl_c_after(argv: list[str], ready: str, after_s: float, timeout_s: float = 120.0) -> tuple[int, str, int]:
    """Run ``argv`` in its own process group (as a shell runs a job) and press Ctrl-C in it.

    Once a line of its stderr holds ``ready`` and ``after_s`` more have passed, SIGINT goes to
    the whole group, as a terminal sends it. Returns (exit code, stderr, the group's id); fails
    when ``ready`` does not appear within ``timeout_s`` or the command ends before it. A command
    still running afterwards is killed with its group.
    """
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=as_a_terminal_job,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + timeout_s
        while not any(ready in line for line in lines):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"{ready!r} never appeared on stderr: " + "".join(lines)[-2000:])
            time.sleep(0.05)
        time.sleep(after_s)
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=60)
        reader.join(timeout=10)
        return code, "".join(lines), proc.pid
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
