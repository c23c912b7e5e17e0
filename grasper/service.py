"""The grasper over zenoh: scene frames in, grasp results out, for every camera.

Shaped like every DemoGrasp service (:mod:`demograsp.service`): ``serve(planner, config,
zenoh_config, *, stop, on_ready)``; the planner (:class:`grasper.planner.GraspPlanner`) is
the transport-free core. Three kinds of threads:

- zenoh's receive thread runs the ``camera/*/rgbd`` callback: it decodes and checks the
  frame (a few milliseconds: a malformed one is answered on ``errors/grasper`` at once)
  and stores it as its camera's newest, replacing any frame not yet taken. When frames
  come faster than the worker plans, the older ones are dropped: no queue grows.
- one worker plans: ``grasp`` queries first (each is a request and gets its own answer),
  then the newest frame of each camera in turn; it publishes a ``grasp_result`` on
  ``grasps/<camera_id>`` with congestion control BLOCK (a result is never dropped).
- one reload thread follows the library (:mod:`grasper.feeds`) and builds the planner of
  a new version off the worker's thread, reusing the models of unchanged records; the
  worker swaps it in between two frames, so the frame in progress is never lost.

Any bad frame or failing plan becomes an error report (and a query's error reply) by the
shared :class:`~demograsp.service.ErrorPolicy`; the service keeps serving.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from demograsp import keys
from demograsp.errors import DemoGraspError, FormatError
from grasper.config import GrasperConfig

__all__ = ["ServeConfig", "serve", "PROCESS", "TARGET_PARAMETER"]

PROCESS = "grasper"
TARGET_PARAMETER = "target"  # grasp?target=<name>: only that object
log = logging.getLogger(__name__)


@dataclass
class ServeConfig:
    """What to serve and how long.

    Attributes:
        grasper: every tuning value (its ``service`` section: polling and timeouts).
        feed: where new library versions come from (:mod:`grasper.feeds`; None: never reload).
        build: ``view -> planner`` for a new version (default: a :class:`GraspPlanner` sharing
            the running planner's model and IK caches).
        namespace: zenoh key namespace.
        max_frames: stop after planning this many frames (0: run until stopped).
        duration_s: stop after this long (0: run until stopped).
        stats: a dict the service keeps its counters in while it runs (frames received, planned,
            dropped for newer ones, queries, rejected, library reloads); ``serve`` also returns it.
    """

    grasper: GrasperConfig = field(default_factory=GrasperConfig)
    feed: object = None
    build: Callable | None = None
    namespace: str = keys.DEFAULT_NAMESPACE
    max_frames: int = 0
    duration_s: float = 0.0
    stats: dict = field(default_factory=dict)


class _Latest:
    """The newest checked frame of each camera; a newer one replaces what was not yet taken."""

    def __init__(self):
        self._frames: dict[str, object] = {}
        self._order: list[str] = []
        self._cond = threading.Condition()
        self.dropped = 0
        self.on_drop = None

    def put(self, camera: str, frame) -> None:
        with self._cond:
            if camera in self._frames:
                self.dropped += 1
                if self.on_drop is not None:
                    self.on_drop()
            else:
                self._order.append(camera)
            self._frames[camera] = frame
            self._cond.notify()

    def take(self, timeout_s: float):
        """(camera, frame) of the camera waiting longest, or None after ``timeout_s``."""
        with self._cond:
            if not self._order:
                self._cond.wait(timeout_s)
            if not self._order:
                return None
            camera = self._order.pop(0)
            return camera, self._frames.pop(camera)

    def wake(self) -> None:
        with self._cond:
            self._cond.notify_all()


def _camera_of(key: str, namespace: str) -> str:
    """The ``<camera_id>`` of ``demograsp/<ns>/camera/<camera_id>/rgbd``."""
    head = f"{keys.prefix(namespace)}/camera/"
    if not key.startswith(head) or not key.endswith("/rgbd"):
        raise FormatError(f"frame on {key!r}: not a {keys.camera_rgbd('<id>', namespace)} key")
    return keys.validate_namespace(key[len(head) : -len("/rgbd")])


def _decode(payload: bytes, config: GrasperConfig):
    """A checked scene frame (decoded, depth usable), or the error saying why not."""
    from demograsp.protocol import SceneFrame
    from grasper.scene import check_depth

    frame = SceneFrame.from_bytes(payload)
    check_depth(frame, config.scene)
    return frame


class _Planners:
    """The running planner and the next one (built by the reload thread, swapped in by the worker)."""

    def __init__(self, planner, build: Callable):
        self.current = planner
        self._next = None
        self._lock = threading.Lock()
        self._build = build
        self.reloads = 0

    def offer(self, view) -> None:
        planner = self._build(view, self.current)
        with self._lock:
            self._next = planner
        log.info("grasper: library version %d prepared", planner.version)

    def swap(self) -> bool:
        """Put the next planner in place, if there is one; whether it did."""
        with self._lock:
            if self._next is None:
                return False
            self.current, self._next = self._next, None
            self.reloads += 1
        log.info("grasper: library version %d loaded", self.current.version)
        return True

    @property
    def version(self) -> int:
        with self._lock:
            newest = self._next if self._next is not None else self.current
        return -1 if newest is None else newest.version


def _default_build(config: GrasperConfig):
    def build(view, previous):
        from grasper.planner import GraspPlanner

        cache = getattr(previous, "cache", None)
        ik_cache = getattr(previous, "ik_cache", None)
        return GraspPlanner(view, config, cache=cache, ik_cache=ik_cache)

    return build


class NotLoadedError(DemoGraspError):
    """No library version has arrived yet: retrying may help (kind ``busy``)."""

    error_kind = "busy"


def _reload_loop(feed, planners: _Planners, errors, stop: threading.Event, poll_s: float) -> None:
    while not stop.wait(poll_s):
        try:
            view = feed.latest()
            if view is not None and view.number != planners.version:
                planners.offer(view)
        except Exception as exc:  # noqa: BLE001 - a bad version must not end following the library
            errors.report("library version", exc)


def serve(planner, config: ServeConfig, zenoh_config, *, stop: threading.Event | None = None, on_ready=None) -> dict:
    """Serve until ``stop``, ``max_frames``/``duration_s`` or Ctrl-C; returns counters.

    Args:
        planner: the core (``plan(frame, target) -> GraspResult`` and ``version``); None to wait
            for the feed's first version.
        config: what to serve.
        zenoh_config: a ready ``zenoh.Config``.
        stop: ends the service when set.
        on_ready: called once the service listens.
    """
    import zenoh

    from demograsp.service import ErrorPolicy
    from demograsp.transport import open_session

    stop = stop or threading.Event()
    halt = threading.Event()  # ends the reload thread with the service
    settings = config.grasper.service
    ns = config.namespace
    feed = config.feed
    planners = _Planners(planner, config.build or _default_build(config.grasper))
    latest = _Latest()
    stats = config.stats
    stats.update(received=0, planned=0, queries=0, dropped=0, rejected=0, reloads=0)
    with open_session(zenoh_config) as session:
        errors = ErrorPolicy(session, PROCESS, ns)
        publishers: dict[str, object] = {}

        def dropped() -> None:
            stats["dropped"] += 1

        latest.on_drop = dropped

        def on_frame(sample) -> None:
            key = str(sample.key_expr)
            payload = sample.payload.to_bytes()

            def check():
                camera = _camera_of(key, ns)
                latest.put(camera, _decode(payload, config.grasper))

            errors.guard(f"frame on {key} ({len(payload)} bytes)", check)
            stats["received"] += 1
            stats["rejected"] = errors.rejected

        subscriber = session.declare_subscriber(keys.camera_rgbd("*", ns), on_frame)
        queryable = session.declare_queryable(keys.grasp_query(ns))
        if feed is not None:
            feed.start(session)
        reloader = None
        if feed is not None:
            reloader = threading.Thread(
                target=_reload_loop,
                args=(feed, planners, errors, halt, getattr(feed, "poll_s", settings.library_poll_s)),
                name="grasper-reload",
                daemon=True,
            )
            reloader.start()
        log.info("grasper: frames from %s, results on %s", keys.camera_rgbd("*", ns), keys.grasps("*", ns))
        if on_ready is not None:
            on_ready()

        def plan(frame, target=None):
            if planners.swap():  # between frames: a new library version takes over here
                stats["reloads"] = planners.reloads
            if planners.current is None:
                raise NotLoadedError("no library version loaded yet (is `demograsp library serve` running?); try again")
            return planners.current.plan(frame, target)

        def answer(query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            stats["queries"] += 1

            def handle():
                target = query.parameters.get(TARGET_PARAMETER)
                frame = _decode(payload, config.grasper)
                query.reply(query.key_expr, plan(frame, target or None).to_bytes())

            try:
                errors.guard(f"grasp query ({len(payload)} bytes)", handle, query.reply_err)
            finally:
                query.drop()  # the final reply: the querier stops waiting now, not at its timeout

        def publish(camera: str, frame) -> None:
            result = plan(frame)
            result.camera_id = camera  # the camera of the key it came on, and of grasps/<camera_id>
            publisher = publishers.get(camera)
            if publisher is None:
                publisher = publishers[camera] = session.declare_publisher(
                    keys.grasps(camera, ns), congestion_control=zenoh.CongestionControl.BLOCK
                )
            publisher.put(result.to_bytes())
            stats["planned"] += 1

        start = time.monotonic()
        try:
            while not stop.is_set():
                if config.duration_s and time.monotonic() - start >= config.duration_s:
                    break
                if config.max_frames and stats["planned"] >= config.max_frames:
                    break
                query = queryable.try_recv()
                if query is not None:
                    answer(query)
                    continue
                item = latest.take(settings.idle_poll_s)
                if item is None:
                    if planners.swap():
                        stats["reloads"] = planners.reloads
                    continue
                camera, frame = item
                errors.guard(f"frame {frame.frame_id} of camera {camera}", lambda c=camera, f=frame: publish(c, f))
                stats["rejected"] = errors.rejected
        except KeyboardInterrupt:
            pass
        finally:
            halt.set()
            latest.wake()
            if reloader is not None:
                reloader.join(timeout=10)
            if feed is not None:
                feed.close()
            subscriber.undeclare()
            queryable.undeclare()
            errors.close()
    stats.update(rejected=errors.rejected, reloads=planners.reloads)
    return stats
