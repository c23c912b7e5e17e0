"""Where things live: the repository, the shared data beside it, per-user data."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["repo_root", "shared_dir", "ycb_dir", "user_data_dir"]


def repo_root() -> Path:
    """The checkout this package was imported from (editable install)."""
    return Path(__file__).resolve().parent.parent


def shared_dir() -> Path | None:
    """The shared data folder: ``$DEMOGRASP_SHARED`` or ``../shared`` beside the checkout.

    Returns None when it is absent (a fresh machine): callers that need it say so.
    """
    env = os.environ.get("DEMOGRASP_SHARED")
    candidates = [Path(env)] if env else []
    candidates.append(repo_root().parent / "shared")
    for path in candidates:
        if path.is_dir():
            return path
    return None


def ycb_dir() -> Path | None:
    """``<shared>/objects/ycb`` if present, else None."""
    shared = shared_dir()
    if shared is None:
        return None
    path = shared / "objects" / "ycb"
    return path if path.is_dir() else None


def user_data_dir() -> Path:
    """Per-user data directory (``$DEMOGRASP_HOME`` or the platform's user data dir)."""
    env = os.environ.get("DEMOGRASP_HOME")
    if env:
        return Path(env)
    from platformdirs import user_data_path

    return user_data_path("demograsp", appauthor=False)
