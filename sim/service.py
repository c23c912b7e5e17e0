"""The sim process over zenoh: publishes head-camera frames, executes grasp commands.

Shaped like every DemoGrasp service (:mod:`demograsp.service`): ``serve(world, config,
zenoh_config, *, stop, on_ready)``. Everything runs on one thread (PyBullet is not
thread-safe): the loop publishes a frame whenever one is due and answers queued grasp
commands in between; while a command is being planned, frames keep being published
between its planning attempts, and planning one command is bounded by
``GraspingConfig.max_planning_s``. Any bad or failing command is answered with an error
reply, reported on ``errors/sim``, and the loop goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

from demograsp import keys
from demograsp.protocol import GraspCommand
from sim.config import ServiceConfig

__all__ = ["ServeConfig", "serve", "PROCESS"]

PROCESS = "sim"
log = logging.getLogger(__name__)


@dataclass
class ServeConfig:
    """How long and where to serve (the world itself is a :class:`sim.world.world.SimWorld`).

    Attributes:
        settings: the typed service section (frame rate, reset after a grasp).
        max_frames: stop after this many frames (0: run until stopped).
        duration_s: stop after this long (0: run until stopped).
        namespace: zenoh key namespace.
    """

    settings: ServiceConfig = field(default_factory=ServiceConfig)
    max_frames: int = 0
    duration_s: float = 0.0
    namespace: str = keys.DEFAULT_NAMESPACE


class _Frames:
    """Publishes a camera frame whenever one is due."""

    def __init__(self, world, publisher, rate_hz: float, stats: dict):
        self.world, self.publisher, self.stats = world, publisher, stats
        self.period = 1.0 / rate_hz
        self.next_at = time.monotonic()

    def due_in(self) -> float:
        return self.next_at - time.monotonic()

    def publish_if_due(self) -> None:
        now = time.monotonic()
        if now >= self.next_at:
            self.publisher.put(self.world.capture().to_bytes())
            self.stats["frames"] += 1
            self.next_at = now + self.period


def serve(world, config: ServeConfig, zenoh_config, *, stop: threading.Event | None = None, on_ready=None) -> dict:
    """Run until ``max_frames``/``duration_s``, ``stop`` or Ctrl-C; returns counters."""
    import zenoh

    from demograsp.service import ErrorPolicy
    from demograsp.transport import open_session

    stats = {"frames": 0, "commands": 0, "rejected": 0, "successes": 0}
    frame_key = keys.camera_rgbd(world.config.camera_id, config.namespace)
    with open_session(zenoh_config) as session:
        frames = _Frames(
            world,
            session.declare_publisher(frame_key, congestion_control=zenoh.CongestionControl.BLOCK),
            config.settings.rate_hz,
            stats,
        )
        errors = ErrorPolicy(session, PROCESS, config.namespace)
        queryable = session.declare_queryable(keys.sim_command(config.namespace))
        log.info("sim: publishing %s, executing on %s", frame_key, keys.sim_command(config.namespace))
        if on_ready is not None:
            on_ready()
        start = time.monotonic()
        try:
            while not (stop is not None and stop.is_set()):
                if config.duration_s and time.monotonic() - start >= config.duration_s:
                    break
                if config.max_frames and stats["frames"] >= config.max_frames:
                    break
                query = queryable.try_recv()
                if query is not None:
                    _answer(world, query, errors, frames, config, stats)
                    continue
                if frames.due_in() <= 0:
                    frames.publish_if_due()
                else:
                    time.sleep(min(0.005, frames.due_in()))
        except KeyboardInterrupt:
            pass
    stats["rejected"] = errors.rejected
    return stats


def _answer(world, query, errors, frames: _Frames, config: ServeConfig, stats: dict) -> None:
    """Execute one grasp command query; any bad input or failure becomes an error reply."""
    payload = query.payload.to_bytes() if query.payload is not None else b""

    def handle():
        command = GraspCommand.from_bytes(payload)
        outcome = world.execute(command, between_attempts=frames.publish_if_due)
        query.reply(query.key_expr, outcome.to_bytes())
        stats["commands"] += 1
        stats["successes"] += int(outcome.success)
        if config.settings.reset_after_grasp:
            world.reset()

    errors.guard(f"grasp command ({len(payload)} bytes)", handle, query.reply_err)
