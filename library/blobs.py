"""A content-addressed blob store: files named by their sha256, written crash-safely.

A blob is written to ``tmp/<pid>-<random>.tmp``, fsynced, renamed into
``blobs/<2 hex>/<62 hex>`` with ``os.replace`` and the directory fsynced, so a blob file
either does not exist or holds exactly the bytes its name promises. Used for the library
itself and for the local cache of a remote reader.
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
import time
from collections.abc import Iterator
from pathlib import Path

from demograsp.errors import FormatError, NotFoundError
from library.format import BLOBS_DIR, TMP_DIR, blob_relpath, validate_hash

__all__ = ["BlobStore"]

_STALE_TMP_S = 3600.0  # a temp file of a live process older than this is abandoned as well
_PID = re.compile(r"[1-9][0-9]{0,9}")  # ASCII digits: str.isdigit() and int() accept far more


def parse_pid(text: str) -> int | None:
    """The process id written in a temp file name, or None if ``text`` is not one."""
    return int(text) if _PID.fullmatch(text) else None


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class BlobStore:
    """Blobs by sha256 under ``root``.

    Args:
        root: folder holding ``blobs/`` and ``tmp/`` (created when missing).
        durable: fsync files and folders (turn off only for throwaway caches in tests).
    """

    def __init__(self, root: Path, durable: bool = True):
        self.root = Path(root)
        self.durable = durable
        self.blobs_dir = self.root / BLOBS_DIR
        self.tmp_dir = self.root / TMP_DIR
        self.blobs_dir.mkdir(parents=True, exist_ok=True)
        self.tmp_dir.mkdir(parents=True, exist_ok=True)

    def path(self, sha256: str) -> Path:
        return self.root / blob_relpath(validate_hash(sha256))

    def has(self, sha256: str) -> bool:
        return self.path(sha256).is_file()

    def put(self, data: bytes, sha256: str | None = None) -> str:
        """Store ``data`` durably and return its sha256; a blob already present is only touched."""
        digest = hashlib.sha256(data).hexdigest()
        if sha256 is not None and sha256 != digest:
            raise FormatError(f"blob claimed to be {sha256[:16]}... hashes to {digest[:16]}...")
        final = self.path(digest)
        if final.is_file() and final.stat().st_size == len(data):
            os.utime(final)  # refresh mtime: a garbage collector spares recently used blobs
            # The writer that renamed it may have been killed before it fsynced the folders:
            # make its name durable before a version that needs it can commit.
            self._sync_name(final)
            return digest
        final.parent.mkdir(exist_ok=True)
        tmp = self.tmp_dir / f"{os.getpid()}-{secrets.token_hex(8)}.tmp"
        with open(tmp, "wb") as f:
            f.write(data)
            if self.durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, final)
        self._sync_name(final)
        return digest

    def _sync_name(self, final: Path) -> None:
        """Fsync the shard folder (the blob's entry) and ``blobs/`` (the shard's entry, new or not)."""
        if self.durable:
            _fsync_dir(final.parent)
            _fsync_dir(self.blobs_dir)

    def get(self, sha256: str, verify: bool = True) -> bytes:
        """The blob's bytes; raises NotFoundError if absent, FormatError if damaged (when verifying)."""
        path = self.path(sha256)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise NotFoundError(f"blob {sha256} is missing from {self.root}") from None
        if verify and hashlib.sha256(data).hexdigest() != sha256:
            raise FormatError(
                f"blob {sha256} at {path} is damaged (its content no longer matches its hash); "
                "run `demograsp library verify`"
            )
        return data

    def size(self, sha256: str) -> int:
        return self.path(sha256).stat().st_size

    def hashes(self) -> Iterator[str]:
        """Every stored blob hash (from file names; not verified)."""
        for shard in sorted(self.blobs_dir.iterdir()):
            if shard.is_dir() and len(shard.name) == 2:
                for f in sorted(shard.iterdir()):
                    if len(f.name) == 62:
                        yield shard.name + f.name

    def delete(self, sha256: str) -> None:
        self.path(sha256).unlink(missing_ok=True)

    def remove_stale_temp_files(self) -> int:
        """Delete temp files of processes that died mid-write; returns how many were removed."""
        removed = 0
        now = time.time()
        for tmp in self.tmp_dir.glob("*.tmp"):
            pid = parse_pid(tmp.name.split("-", 1)[0])
            if pid is None:
                continue  # not a writer's temp file
            try:
                dead = pid != os.getpid() and not _pid_alive(pid)
                if dead or now - tmp.stat().st_mtime > _STALE_TMP_S:
                    tmp.unlink()
                    removed += 1
            except FileNotFoundError:
                continue
        return removed

    def disk_bytes(self) -> int:
        return sum(self.path(h).stat().st_size for h in self.hashes())
