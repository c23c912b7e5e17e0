"""``demograsp teacher serve``: the ``teach`` queryable (SPEC), demonstrations uploaded in chunks.

Shaped like every DemoGrasp service: ``serve(store, config, zenoh_config, *, stop, on_ready)``.
Uploads (:mod:`teacher.messages`) land in a private folder per upload under
``config.work_dir``; an upload that stops half-way (client killed, network gone) is removed
after ``upload_timeout_s`` without a word, and nothing of it reaches the library. One
demonstration is taught at a time by a worker thread; ``max_queued`` more wait (their
``teach_end`` query gets progress replies meanwhile), any beyond get a "busy" error. Bad
messages get an error reply and an :class:`~demograsp.protocol.ErrorReport` on
``errors/teacher``; the service keeps serving.
"""

from __future__ import annotations

import logging
import queue
import shutil
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from demograsp import keys
from demograsp.errors import DemoGraspError, FormatError, InputError, NotFoundError

__all__ = ["TeachServeConfig", "TeachService", "serve", "PROCESS", "BusyError"]

PROCESS = "teacher"
log = logging.getLogger(__name__)


class BusyError(DemoGraspError):
    """The teacher is teaching and its queue is full: try again later."""

    error_kind = "busy"


@dataclass
class TeachServeConfig:
    """Service settings.

    Attributes:
        namespace: zenoh key prefix.
        work_dir: where uploads are held while they arrive.
        chunk_bytes: the most one chunk may carry.
        upload_timeout_s: an upload with no chunk for this long is dropped.
        max_queued: demonstrations waiting behind the one being taught.
        max_upload_bytes: the most one demonstration may be.
    """

    namespace: str = keys.DEFAULT_NAMESPACE
    work_dir: Path = field(default_factory=lambda: Path("out/teacher_uploads"))
    chunk_bytes: int = 8 * 1024 * 1024
    upload_timeout_s: float = 30.0
    max_queued: int = 1
    max_upload_bytes: int = 2 * 1024**3


@dataclass
class _Upload:
    upload_id: str
    name: str
    folder: Path
    expected: dict[str, int]
    masks: bool
    completion: bool
    received: dict[str, int] = field(default_factory=dict)
    touched: float = field(default_factory=time.monotonic)
    queued: bool = False

    @property
    def complete(self) -> bool:
        return all(self.received.get(p, 0) == n for p, n in self.expected.items())


class TeachService:
    """Serves the ``teach`` queryable on an open zenoh session.

    Args:
        store: where records go (:class:`teacher.store.LocalStore` or ``RemoteStore``).
        session: an open zenoh session.
        config: the service's settings.
        teacher_config: the teacher's typed config.
    """

    def __init__(self, store, session, config: TeachServeConfig, teacher_config):
        from demograsp.service import ErrorPolicy

        self.store = store
        self.config = config
        self.teacher_config = teacher_config
        self.errors = ErrorPolicy(session, PROCESS, config.namespace)
        self.uploads: dict[str, _Upload] = {}
        self.lock = threading.Lock()
        self.jobs: queue.Queue = queue.Queue(maxsize=max(1, config.max_queued + 1))
        self.stopping = threading.Event()
        self.taught = 0
        config.work_dir.mkdir(parents=True, exist_ok=True)
        for stale in config.work_dir.glob("upload-*"):  # left by a killed service: never taught
            shutil.rmtree(stale, ignore_errors=True)
        self.worker = threading.Thread(target=self._work, name="teacher", daemon=True)
        self.janitor = threading.Thread(target=self._sweep, name="uploads", daemon=True)
        self.worker.start()
        self.janitor.start()
        self.queryable = session.declare_queryable(keys.teach_query(config.namespace), self._on_query)

    # -- queries ----------------------------------------------------------------------------

    def _on_query(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""

        def handle():
            from teacher.messages import BEGIN, CHUNK, decode_request

            kind, fields, data = decode_request(payload)
            if kind == BEGIN:
                query.reply(query.key_expr, self._begin(fields))
            elif kind == CHUNK:
                query.reply(query.key_expr, self._chunk(fields, data))
            else:
                self._end(fields, query)  # replies later, from the worker: the query stays open
                return "kept"
            return None

        kept = self.errors.guard(f"teach request ({len(payload)} bytes)", handle, query.reply_err)
        if kept != "kept":
            query.drop()

    def _begin(self, f: dict) -> bytes:
        from library.format import validate_name
        from teacher.messages import encode_ack

        validate_name(f["name"])
        expected = {p: n for p, n in f["files"]}
        total = sum(expected.values())
        if total > self.config.max_upload_bytes:
            raise InputError(f"an upload of {total} bytes exceeds {self.config.max_upload_bytes}")
        if self.jobs.full():
            raise BusyError(
                "the teacher is busy: another demonstration is being taught and the queue is full; "
                "try again in a minute"
            )
        upload_id = uuid.uuid4().hex
        folder = self.config.work_dir / f"upload-{upload_id}"
        folder.mkdir(parents=True)
        with self.lock:
            self.uploads[upload_id] = _Upload(upload_id, f["name"], folder, expected, f["masks"], f["completion"])
        return encode_ack(upload_id=upload_id, chunk_bytes=self.config.chunk_bytes)

    def _upload(self, upload_id: str) -> _Upload:
        with self.lock:
            upload = self.uploads.get(upload_id)
        if upload is None:
            raise NotFoundError(
                f"no upload {upload_id}: it was never begun, or it timed out "
                f"({self.config.upload_timeout_s:g} s without a chunk); begin again"
            )
        return upload

    def _chunk(self, f: dict, data: bytes) -> bytes:
        from teacher.messages import encode_ack

        upload = self._upload(f["upload_id"])
        if len(data) > self.config.chunk_bytes:
            raise InputError(f"a chunk of {len(data)} bytes exceeds the {self.config.chunk_bytes} agreed")
        at = 0
        for path, offset, size in f["files"]:
            want = upload.expected.get(path)
            if want is None or offset + size > want or offset != upload.received.get(path, 0):
                raise FormatError(
                    f"chunk for {path} at {offset} does not continue the upload (expected "
                    f"offset {upload.received.get(path, 0)} of {want})"
                )
            target = upload.folder / path
            target.parent.mkdir(parents=True, exist_ok=True)
            with open(target, "ab") as out:
                out.write(data[at : at + size])
            at += size
            upload.received[path] = offset + size
        upload.touched = time.monotonic()
        return encode_ack(upload_id=upload.upload_id, received_bytes=sum(upload.received.values()))

    def _end(self, f: dict, query) -> None:
        upload = self._upload(f["upload_id"])
        if not upload.complete:
            missing = [p for p, n in upload.expected.items() if upload.received.get(p, 0) != n]
            raise FormatError(
                f"upload {upload.upload_id} is incomplete: {len(missing)} files missing or short (first: {missing[0]})"
            )
        upload.queued = True
        try:
            self.jobs.put_nowait((upload, query))
        except queue.Full:
            upload.queued = False
            raise BusyError("the teacher is busy: its queue is full; try again in a minute") from None
        from teacher.messages import encode_progress

        query.reply(query.key_expr, encode_progress("queued", self.jobs.qsize(), self.jobs.maxsize))

    # -- work ---------------------------------------------------------------------------------

    def _work(self) -> None:
        from teacher.messages import encode_progress, encode_result
        from teacher.pipeline import Teacher
        from teacher.store import commit

        while not self.stopping.is_set():
            try:
                upload, query = self.jobs.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                query.reply(query.key_expr, encode_progress("teaching", 0, 1))
                result = Teacher(self.teacher_config).run(upload.folder, upload.name, upload.masks, upload.completion)
                commit(result, self.store, self.teacher_config, f"teach {upload.name} (uploaded)")
                self._forget(upload)  # before the reply: whoever reads it finds nothing of the upload left
                query.reply(query.key_expr, encode_result(result.summary()))
                self.taught += 1
            except Exception as exc:  # noqa: BLE001 - every failure is an error reply; the service lives on
                self._forget(upload)
                report = self.errors.report(f"teaching {upload.name}", exc)
                try:
                    query.reply_err(report.to_bytes())
                except Exception:
                    log.exception("teacher: could not send the error reply")
            finally:
                query.drop()

    def _forget(self, upload: _Upload) -> None:
        with self.lock:
            self.uploads.pop(upload.upload_id, None)
        shutil.rmtree(upload.folder, ignore_errors=True)

    def _sweep(self) -> None:
        """Drop uploads that stopped half-way: nothing of them is kept."""
        while not self.stopping.wait(1.0):
            now = time.monotonic()
            with self.lock:
                stale = [
                    u for u in self.uploads.values() if not u.queued and now - u.touched > self.config.upload_timeout_s
                ]
            for upload in stale:
                log.warning("teacher: upload %s of %r timed out; dropped", upload.upload_id, upload.name)
                self._forget(upload)

    def close(self) -> None:
        self.stopping.set()
        self.queryable.undeclare()
        self.worker.join(timeout=10)
        self.janitor.join(timeout=5)
        self.errors.close()
        for upload in list(self.uploads.values()):
            self._forget(upload)


def serve(
    store,
    config: TeachServeConfig,
    zenoh_config,
    *,
    stop: threading.Event | None = None,
    on_ready=None,
    teacher_config=None,
) -> dict:
    """Serve until ``stop`` (or Ctrl-C); returns counters.

    ``store`` may also be a callable ``session -> store`` (a library served over the same session).
    """
    from demograsp.service import wait_until_stopped
    from demograsp.transport import open_session
    from teacher.config import TeacherConfig

    with open_session(zenoh_config) as session:
        if callable(store):
            store = store(session)
        service = TeachService(store, session, config, teacher_config or TeacherConfig())
        if on_ready is not None:
            on_ready()
        try:
            wait_until_stopped(stop)
        finally:
            service.close()
            store.close()
    return {"taught": service.taught, "rejected": service.errors.rejected}
