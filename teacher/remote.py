"""``demograsp teach DEMO_DIR --remote``: upload a demonstration to a running teacher and wait for it.

The client sends only what the teacher reads (intrinsic.json, meta.json, color/, depth/ and,
with ``--masks``, mask/), in chunks of the size the teacher names, with a progress bar for
the upload and one for the teaching, and returns the teacher's summary (what a local
``demograsp teach --json`` prints).
"""

from __future__ import annotations

from pathlib import Path

from demograsp import keys
from demograsp.errors import DemoGraspError, FormatError, InputError, NotFoundError

__all__ = ["demonstration_files", "upload_and_teach"]

_ERRORS = {"input": InputError, "not_found": NotFoundError, "format": FormatError}


def demonstration_files(demo_dir: Path, masks: bool) -> list[tuple[str, Path]]:
    """(relative path, file) of everything the teacher reads from the folder, checked first."""
    from demograsp.demo_folder import read_demo_folder

    folder = read_demo_folder(Path(demo_dir))
    if masks and not folder.has_masks:
        raise InputError(f"{folder.root}: --masks given but the folder has no mask/ with one PNG per frame")
    files = [("intrinsic.json", folder.root / "intrinsic.json")]
    if (folder.root / "meta.json").is_file():
        files.append(("meta.json", folder.root / "meta.json"))
    for sub in ("color", "depth") + (("mask",) if masks else ()):
        files += [(f"{sub}/{i:06d}.png", folder.root / sub / f"{i:06d}.png") for i in range(folder.frame_count)]
    return files


class TeacherError(DemoGraspError):
    """The teacher refused or failed (the message is its own)."""


def _raise(reply_err) -> None:
    from demograsp.protocol import ErrorReport

    report = ErrorReport.from_bytes(reply_err.payload.to_bytes())
    raise _ERRORS.get(report.kind, TeacherError)(f"the teacher says: {report.why}")


def _ask(session, key: str, payload: bytes, timeout_s: float):
    from teacher.messages import decode_reply

    replies = list(session.get(key, payload=payload, timeout=timeout_s))
    if not replies:
        raise InputError(
            f"no teacher answered on {key} within {timeout_s:g} s: is `demograsp teacher serve` "
            "running and reachable (--connect)?"
        )
    if replies[0].err is not None:
        _raise(replies[0].err)
    return decode_reply(replies[0].ok.payload.to_bytes())


def upload_and_teach(
    demo_dir: Path,
    name: str,
    session,
    namespace: str = keys.DEFAULT_NAMESPACE,
    masks: bool = False,
    completion: bool = True,
    show: bool = True,
    timeout_s: float = 30.0,
    teach_timeout_s: float = 900.0,
) -> dict:
    """Upload, then teach; returns the teacher's summary dict."""
    from demograsp.progress import progress_bar
    from teacher.messages import PROGRESS, RESULT, decode_reply, encode_begin, encode_chunk, encode_end

    key = keys.teach_query(namespace)
    files = demonstration_files(demo_dir, masks)
    sizes = [(rel, path.stat().st_size) for rel, path in files]
    _, ack = _ask(session, key, encode_begin(name, sizes, masks, completion), timeout_s)
    upload_id, chunk_bytes = ack["upload_id"], int(ack["chunk_bytes"])
    total = sum(n for _, n in sizes)
    with progress_bar(total, "upload", unit="B", enabled=show) as bar:
        parts, data = [], bytearray()
        for rel, path in files:
            content = path.read_bytes()
            if not content:
                parts.append((rel, 0, 0))
            offset = 0
            while offset < len(content):  # a file larger than a chunk spans several
                take = min(chunk_bytes - len(data), len(content) - offset)
                parts.append((rel, offset, take))
                data += content[offset : offset + take]
                offset += take
                if len(data) >= chunk_bytes:
                    _ask(session, key, encode_chunk(upload_id, parts, bytes(data)), timeout_s)
                    bar.update(len(data))
                    parts, data = [], bytearray()
        if parts:
            _ask(session, key, encode_chunk(upload_id, parts, bytes(data)), timeout_s)
            bar.update(len(data))
    summary = None
    with progress_bar(None, "teaching", unit="step", enabled=show) as bar:
        for reply in session.get(key, payload=encode_end(upload_id), timeout=teach_timeout_s):
            if reply.err is not None:
                _raise(reply.err)
            kind, fields = decode_reply(reply.ok.payload.to_bytes())
            if kind == PROGRESS:
                bar.set_description(f"teaching ({fields['stage']})")
                bar.update(1)
            elif kind == RESULT:
                summary = fields["summary"]
    if summary is None:
        raise InputError(f"the teacher gave no result within {teach_timeout_s:g} s")
    return summary
