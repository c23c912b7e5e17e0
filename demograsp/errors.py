"""User-facing errors.

Every mistake a user can make (a bad flag, an unknown object, an unreadable file, a
malformed message) raises a subclass of :class:`DemoGraspError`. The command line prints
its message and exits with status 2; services publish it on ``errors/<process>`` and keep
running. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = [
    "DemoGraspError",
    "InputError",
    "NotFoundError",
    "UnreachableError",
    "FormatError",
    "NotBuiltError",
]


class DemoGraspError(Exception):
    """Base class: a problem with the user's input, with a message saying what to do."""

    exit_code = 2


class InputError(DemoGraspError):
    """An argument, flag or file is present but wrong (out of range, malformed)."""


class NotFoundError(DemoGraspError):
    """A named thing (object, record, version, file) does not exist."""


class UnreachableError(DemoGraspError):
    """A requested pose cannot be reached by the robot."""


class FormatError(DemoGraspError):
    """Data on disk or on the wire has an unknown or damaged format."""


class NotBuiltError(DemoGraspError):
    """A command whose component is not part of this build yet (the message says which)."""

    exit_code = 3
