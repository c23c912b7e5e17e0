"""The on-disk format of a library: version, layout, limits and name rules (docs/library-format.md).

Like a dataset format with a codebase version, everything that decides how bytes are laid
out on disk is named here, so the store, the verifier and the docs agree. A library
written by a newer format is refused with an explicit error instead of being misread.
"""

from __future__ import annotations

import re
from pathlib import Path

from demograsp.errors import FormatError, InputError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RECORD_SCHEMA",
    "MANIFEST_SCHEMA",
    "SHARD_SCHEMA",
    "LIBRARY_INFO_PATH",
    "CATALOG_PATH",
    "BLOBS_DIR",
    "TMP_DIR",
    "Limits",
    "LIMITS",
    "MAX_VERSION",
    "check_format_version",
    "validate_name",
    "validate_hash",
    "parse_version",
    "check_version",
    "blob_relpath",
    "default_library_dir",
]

FORMAT_NAME = "demograsp-library"
FORMAT_VERSION = 1  # bump on any incompatible change of the layout, the catalog or a schema
RECORD_SCHEMA = "demograsp.library.record/1"
MANIFEST_SCHEMA = "demograsp.library.manifest/1"  # a version's root document
SHARD_SCHEMA = "demograsp.library.manifest-shard/1"  # one shard of a version's records

# Path templates, relative to the library root.
LIBRARY_INFO_PATH = "library.json"
CATALOG_PATH = "catalog.sqlite"
BLOBS_DIR = "blobs"
TMP_DIR = "tmp"
_BLOB_PATH = "blobs/{shard}/{rest}"  # shard = first two hex digits of the sha256
DEFAULT_LIBRARY_SUBDIR = "library"  # under the per-user data folder

MAX_VERSION = 2**53 - 1  # version numbers stay exact in any JSON reader (float64)

# Matched with fullmatch: `$` would also accept a trailing newline ("mug\n" as a second "mug").
_VERSION_TEXT = re.compile(r"0|[1-9][0-9]{0,15}")  # ASCII digits, no sign, space, "_" or leading zero
_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")
_HASH = re.compile(r"[0-9a-f]{64}")


class Limits:
    """Upper bounds on what a record may hold; checked before anything is decoded or written."""

    max_json_bytes = 4 * 1024 * 1024  # record.json / manifest documents
    max_blob_bytes = 48 * 1024 * 1024  # one blob (fits a 64 MiB wire message with its header)
    max_record_bytes = 256 * 1024 * 1024  # all blobs of one record together
    max_points = 2_000_000  # point cloud
    max_mesh_vertices = 2_000_000
    max_mesh_faces = 4_000_000
    max_grasps = 256
    max_feature_arrays = 32
    max_hand_params = 32
    max_thumbnail_px = 2048  # width and height
    max_records = 100_000  # per version


LIMITS = Limits()


def check_format_version(found, where: str) -> None:
    """Raise FormatError unless ``found`` is the format version this software reads."""
    if found == FORMAT_VERSION:
        return
    if isinstance(found, int) and not isinstance(found, bool) and found > FORMAT_VERSION:
        raise FormatError(
            f"{where}: library format version {found} is newer than this software reads "
            f"({FORMAT_VERSION}); upgrade demograsp to open it"
        )
    raise FormatError(
        f"{where}: unknown library format version {found!r} (this software reads {FORMAT_VERSION}); "
        "it was not written by a compatible demograsp"
    )


def validate_name(name) -> str:
    """An object name: 1-64 letters, digits, ``_`` or ``-`` (so it is safe as a path part and a key)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        shown = name if not isinstance(name, str) or len(name) <= 80 else name[:80] + "..."
        raise InputError(
            f"object name {shown!r}: use 1-64 letters, digits, '_' or '-' (no spaces, '/', '.' or other characters)"
        )
    return name


def validate_hash(value, what: str = "hash") -> str:
    """A lowercase hex sha256 (64 characters)."""
    if not isinstance(value, str) or not _HASH.fullmatch(value):
        raise InputError(f"{what} {str(value)[:80]!r}: expected 64 lowercase hex digits (a sha256)")
    return value


def parse_version(text, what: str = "version") -> int:
    """A version number written as text (selector, command line): plain ASCII digits, 0 to ``MAX_VERSION``.

    ``int()`` would also read " 1", "+1", "0001", "1_0" and non-ASCII digits, so two spellings
    could name one version and a huge one reach SQLite; raises InputError instead.
    """
    if not isinstance(text, str) or not _VERSION_TEXT.fullmatch(text) or int(text) > MAX_VERSION:
        shown = text if not isinstance(text, str) or len(text) <= 40 else text[:40] + "..."
        raise InputError(
            f"{what} {shown!r}: expected a version number (plain digits 0 to {MAX_VERSION}, no sign or leading zeros)"
        )
    return int(text)


def check_version(number, what: str = "version") -> int:
    """A version number given as a Python int: not a bool, not a float; InputError otherwise."""
    if not isinstance(number, int) or isinstance(number, bool):
        raise InputError(f"{what} {number!r}: expected a version number (an integer)")
    return number


def blob_relpath(sha256: str) -> str:
    """Where the blob with this hash lives, relative to the library (or cache) root."""
    return _BLOB_PATH.format(shard=sha256[:2], rest=sha256[2:])


def default_library_dir() -> Path:
    """Where a library lives unless ``--library`` says otherwise: ``<user data dir>/library``."""
    from demograsp.paths import user_data_dir

    return user_data_dir() / DEFAULT_LIBRARY_SUBDIR
