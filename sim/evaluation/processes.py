"""The other processes of an evaluation: library and grasper services started (and stopped) as
subprocesses on loopback, and the grasper as a grasp source asked over zenoh.

``sim evaluate --method demograsp`` runs the real system: ``demograsp library serve`` serves
the records, ``demograsp grasper serve`` follows it, and every trial's head-camera frame
goes to the grasper's ``grasp`` queryable (with the trial's target); the sim executes the
returned grasps in order. Nothing is shared but zenoh messages. Given ``connect``
endpoints instead, the command joins services that already run.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from demograsp import keys
from demograsp.errors import InputError

__all__ = ["Services", "start_services", "free_port"]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_ready(proc: subprocess.Popen, marker: str, what: str, timeout_s: float) -> None:
    """Read the child's output until ``marker``; keep draining it afterwards."""
    found = threading.Event()
    lines: list[str] = []

    def pump():
        for line in proc.stdout:
            lines.append(line.rstrip())
            del lines[:-20]
            if marker in line:
                found.set()

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not found.wait(0.1):
        if proc.poll() is not None or time.monotonic() > deadline:
            tail = "; ".join(lines[-5:]) or "no output"
            raise InputError(f"the {what} service did not start ({tail})")


@dataclass
class Services:
    """Running service subprocesses; ``endpoint`` is where to connect to them."""

    endpoint: str
    namespace: str
    processes: list[subprocess.Popen] = field(default_factory=list)

    def stop(self) -> None:
        """Stop every started process (SIGTERM, then SIGKILL after 10 s)."""
        for proc in reversed(self.processes):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in reversed(self.processes):
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.processes.clear()

    def __enter__(self) -> Services:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _interrupt_on_sigterm() -> None:
    """From now on SIGTERM reads as Ctrl-C in this process, so the caller's cleanup stops the services.

    Without it a ``kill`` of ``sim evaluate`` (the default signal of ``kill``, ``timeout``,
    systemd and container runtimes) ended the command at once and left its library and
    grasper services running. Only the main thread can set a handler; one already set stays.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)


def start_services(
    library: Path, namespace: str = keys.DEFAULT_NAMESPACE, timeout_s: float = 300.0, config: Path | None = None
) -> Services:
    """Start ``library serve`` (listening on a free loopback port) and ``grasper serve`` joined to it.

    ``config``: a config overrides file the grasper is started with (``--config``). From the
    first call on, SIGTERM to this process interrupts it like Ctrl-C (:func:`_interrupt_on_sigterm`).
    """
    _interrupt_on_sigterm()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    base = [sys.executable, "-m", "demograsp.cli"]
    common = ["--no-multicast", "--namespace", namespace]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    services = Services(endpoint, namespace)
    try:
        lib = subprocess.Popen(
            base + ["library", "serve", "--library", str(library), "--listen", endpoint, *common],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        services.processes.append(lib)
        _wait_ready(lib, "serving version", "library", timeout_s)
        grasper = subprocess.Popen(
            base + ["grasper", "serve", "--connect", endpoint, *common, *(["--config", str(config)] if config else [])],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        services.processes.append(grasper)
        # ready once its first library version is prepared (matching models built), not before
        _wait_ready(grasper, "grasper: library version", "grasper", timeout_s)
    except BaseException:
        services.stop()
        raise
    return services
