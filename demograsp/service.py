"""The one shape of every DemoGrasp service, and its one policy for errors.

Every service module has ``serve(core, config, zenoh_config, *, stop=None, on_ready=None)``:
``core`` is the transport-free object that does the work (a sim world, a library, a
grasp planner), ``config`` the service's settings, ``zenoh_config`` a ready
``zenoh.Config``; ``stop`` (a ``threading.Event``) ends it, ``on_ready`` is called once it
listens. Each request is handled by :meth:`ErrorPolicy.guard`: a user mistake
(:class:`~demograsp.errors.DemoGraspError`) and any unexpected exception alike become an
error reply and an :class:`~demograsp.protocol.ErrorReport` on ``errors/<process>``, and
the service keeps serving. Unexpected ones are also logged with their traceback.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from demograsp import keys
from demograsp.errors import DemoGraspError
from demograsp.protocol import ErrorReport

__all__ = ["ErrorPolicy", "error_report", "wait_until_stopped"]

log = logging.getLogger("demograsp.service")


def error_report(process: str, what: str, exc: BaseException) -> ErrorReport:
    """The error message for an exception: its kind from the class, its text as ``why``."""
    return ErrorReport.from_exception(process, what, exc)


class ErrorPolicy:
    """Reports rejected requests on ``errors/<process>`` and keeps the service alive.

    Args:
        session: an open zenoh session.
        process: the service's name on ``errors/<process>``.
        namespace: the key prefix.
    """

    def __init__(self, session, process: str, namespace: str = keys.DEFAULT_NAMESPACE):
        self.process = process
        self.publisher = session.declare_publisher(keys.errors(process, namespace))
        self.rejected = 0
        self.internal = 0
        self._lock = threading.Lock()

    def report(self, what: str, exc: BaseException) -> ErrorReport:
        """Publish an error report for ``exc`` (and log unexpected ones with their traceback)."""
        report = error_report(self.process, what, exc)
        with self._lock:
            self.rejected += 1
            if not isinstance(exc, DemoGraspError):
                self.internal += 1
        if isinstance(exc, DemoGraspError):
            log.warning("%s: rejected %s: %s", self.process, what, exc)
        else:
            log.error("%s: internal error on %s", self.process, what, exc_info=exc)
        try:
            self.publisher.put(report.to_bytes())
        except Exception:  # a closing session must not turn one bad request into a dead service
            log.exception("%s: could not publish an error report", self.process)
        return report

    def close(self) -> None:
        """Undeclare the ``errors/<process>`` publisher."""
        self.publisher.undeclare()

    def guard(self, what: str, handler: Callable[[], object], reply_err: Callable[[bytes], None] | None = None):
        """Run ``handler()``; on any exception report it, send ``reply_err(report bytes)``, return None."""
        try:
            return handler()
        except Exception as exc:  # noqa: BLE001 - the policy: one request never kills the service
            report = self.report(what, exc)
            if reply_err is not None:
                try:
                    reply_err(report.to_bytes())
                except Exception:
                    log.exception("%s: could not send an error reply", self.process)
            return None


def wait_until_stopped(stop: threading.Event | None, poll_s: float = 0.2) -> None:
    """Block until ``stop`` is set (or forever, until Ctrl-C, when it is None)."""
    event = stop or threading.Event()
    try:
        while not event.wait(poll_s):
            pass
    except KeyboardInterrupt:
        pass
