"""The sim process over zenoh: publishes head-camera frames, executes grasp commands.

Shaped like zenoh's examples: :func:`serve` takes a ready config and a zenoh config.
Everything runs on one thread (PyBullet is not thread-safe): the loop publishes a frame
whenever one is due and answers queued grasp commands in between. A malformed command is
answered with an error reply, reported on ``errors/sim`` and the loop goes on.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from demograsp import keys
from demograsp.errors import DemoGraspError
from demograsp.protocol import ErrorReport, GraspCommand

__all__ = ["ServeConfig", "serve"]

log = logging.getLogger(__name__)


@dataclass
class ServeConfig:
    """Service settings (the world itself is a :class:`sim.world.world.WorldConfig`).

    Attributes:
        rate_hz: frames published per second at most (rendering takes ~0.16 s a frame).
        max_frames: stop after this many frames (0: run until stopped).
        duration_s: stop after this long (0: run until stopped).
        reset_after_grasp: rebuild the scene (next seed) after every executed grasp.
        namespace: zenoh key namespace.
    """

    rate_hz: float = 2.0
    max_frames: int = 0
    duration_s: float = 0.0
    reset_after_grasp: bool = True
    namespace: str = keys.DEFAULT_NAMESPACE


def serve(world, config: ServeConfig, zenoh_config, on_ready=None) -> dict:
    """Run until ``max_frames``/``duration_s`` or Ctrl-C; returns counters."""
    from demograsp.transport import open_session

    stats = {"frames": 0, "commands": 0, "rejected": 0, "successes": 0}
    period = 1.0 / config.rate_hz if config.rate_hz > 0 else 0.0
    frame_key = keys.camera_rgbd(world.config.camera_id, config.namespace)
    with open_session(zenoh_config) as session:
        publisher = session.declare_publisher(frame_key)
        errors = session.declare_publisher(keys.errors("sim", config.namespace))
        queryable = session.declare_queryable(keys.sim_command(config.namespace))
        log.info("sim: publishing %s, executing on %s", frame_key, keys.sim_command(config.namespace))
        if on_ready is not None:
            on_ready()
        start, next_frame = time.monotonic(), time.monotonic()
        try:
            while True:
                now = time.monotonic()
                if config.duration_s and now - start >= config.duration_s:
                    break
                if config.max_frames and stats["frames"] >= config.max_frames:
                    break
                query = queryable.try_recv()
                if query is not None:
                    _answer(world, query, errors, config, stats)
                    continue
                if now >= next_frame:
                    publisher.put(world.capture().to_bytes())
                    stats["frames"] += 1
                    next_frame = now + period
                else:
                    time.sleep(min(0.005, next_frame - now))
        except KeyboardInterrupt:
            pass
    return stats


def _answer(world, query, errors, config: ServeConfig, stats: dict) -> None:
    """Execute one grasp command query; any bad input becomes an error reply."""
    payload = query.payload.to_bytes() if query.payload is not None else b""
    try:
        command = GraspCommand.from_bytes(payload)
        outcome = world.execute(command)
    except DemoGraspError as exc:
        stats["rejected"] += 1
        report = ErrorReport("sim", what=f"grasp command ({len(payload)} bytes)", why=str(exc))
        errors.put(report.to_bytes())
        query.reply_err(report.to_bytes())
        log.warning("sim: rejected a grasp command: %s", exc)
        return
    stats["commands"] += 1
    stats["successes"] += int(outcome.success)
    query.reply(query.key_expr, outcome.to_bytes())
    if config.reset_after_grasp:
        world.reset()
