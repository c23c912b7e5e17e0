"""Wire formats of the DemoGrasp services (see docs/protocol.md)."""

from demograsp.protocol.codec import MAX_MESSAGE_BYTES, SCHEMA_VERSION, decode, encode
from demograsp.protocol.messages import (
    ErrorReport,
    FoundObject,
    GraspCommand,
    GraspOutcome,
    GraspResult,
    SceneFrame,
)

__all__ = [
    "MAX_MESSAGE_BYTES",
    "SCHEMA_VERSION",
    "encode",
    "decode",
    "SceneFrame",
    "GraspResult",
    "FoundObject",
    "GraspCommand",
    "GraspOutcome",
    "ErrorReport",
]
