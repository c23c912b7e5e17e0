"""Zenoh key expressions of the DemoGrasp services, in one place (SPEC.md).

Every key lives under ``demograsp/<namespace>/``; the namespace defaults to ``default``
and lets several independent systems share one zenoh network.
"""

from __future__ import annotations

import re

__all__ = [
    "DEFAULT_NAMESPACE",
    "prefix",
    "camera_rgbd",
    "grasps",
    "grasp_query",
    "errors",
    "library_all",
    "library_events",
    "teach_query",
    "sim_command",
    "validate_namespace",
]

DEFAULT_NAMESPACE = "default"
_TOKEN = re.compile(r"[A-Za-z0-9_\-]{1,64}")  # fullmatch: `$` would accept a trailing newline


def validate_namespace(namespace: str) -> str:
    """A namespace or camera id: 1-64 letters, digits, ``_`` or ``-`` (no key wildcards)."""
    from demograsp.errors import InputError

    if not isinstance(namespace, str) or not _TOKEN.fullmatch(namespace):
        raise InputError(f"zenoh key token {namespace!r}: use 1-64 letters, digits, '_' or '-' (no '/', '*', '$')")
    return namespace


def prefix(namespace: str = DEFAULT_NAMESPACE) -> str:
    return f"demograsp/{validate_namespace(namespace)}"


def camera_rgbd(camera_id: str = "*", namespace: str = DEFAULT_NAMESPACE) -> str:
    """Scene frames of one camera (``*`` to subscribe to all cameras)."""
    cam = camera_id if camera_id == "*" else validate_namespace(camera_id)
    return f"{prefix(namespace)}/camera/{cam}/rgbd"


def grasps(camera_id: str = "*", namespace: str = DEFAULT_NAMESPACE) -> str:
    cam = camera_id if camera_id == "*" else validate_namespace(camera_id)
    return f"{prefix(namespace)}/grasps/{cam}"


def grasp_query(namespace: str = DEFAULT_NAMESPACE) -> str:
    return f"{prefix(namespace)}/grasp"


def errors(process: str = "*", namespace: str = DEFAULT_NAMESPACE) -> str:
    proc = process if process == "*" else validate_namespace(process)
    return f"{prefix(namespace)}/errors/{proc}"


def library_all(namespace: str = DEFAULT_NAMESPACE) -> str:
    return f"{prefix(namespace)}/library/**"


def library_events(namespace: str = DEFAULT_NAMESPACE) -> str:
    return f"{prefix(namespace)}/library/events"


def teach_query(namespace: str = DEFAULT_NAMESPACE) -> str:
    return f"{prefix(namespace)}/teach"


def sim_command(namespace: str = DEFAULT_NAMESPACE) -> str:
    """Queryable of the sim process: grasp commands to execute on the simulated robot."""
    return f"{prefix(namespace)}/sim/execute"
