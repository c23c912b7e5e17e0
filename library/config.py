"""The library's typed config: the tuning values of its service and its remote readers.

``demograsp config dump library`` prints the defaults; ``--config FILE`` (or
``$DEMOGRASP_CONFIG``) overrides them (``[library.remote] resync_s = 5.0``). The format's
limits (:data:`library.format.LIMITS`) are part of the on-disk format, not tuning.
"""

from __future__ import annotations

from pydantic import Field

from demograsp.config import Section

__all__ = ["LibraryServiceConfig", "RemoteConfig", "LibraryConfig"]


class LibraryServiceConfig(Section):
    """``demograsp library serve``.

    Attributes:
        poll_s: how often the service looks for versions committed by other processes.
    """

    poll_s: float = Field(0.1, gt=0)


class RemoteConfig(Section):
    """A reader of a served library (``library.remote.RemoteLibrary``, ``library pull``).

    Attributes:
        timeout_s: how long to wait for each answer.
        resync_s: while following, how often to ask the service for its head, so a version
            whose event was missed (committed while the service was down, or lost) still comes.
        batch: blob queries in flight at once.
    """

    timeout_s: float = Field(10.0, gt=0)
    resync_s: float = Field(2.0, gt=0)
    batch: int = Field(32, ge=1, le=1024)


class LibraryConfig(Section):
    """Every section of the library's config."""

    service: LibraryServiceConfig = LibraryServiceConfig()
    remote: RemoteConfig = RemoteConfig()
