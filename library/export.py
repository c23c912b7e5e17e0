"""Exporting a stored object for viewing in other tools: PLY (object mesh) or GLB (mesh + hands)."""

from __future__ import annotations

from pathlib import Path

from demograsp.errors import InputError
from library.codecs import encode_ply
from library.record import Record

__all__ = ["EXPORTERS", "export_record"]


def _ply(record: Record) -> bytes:
    return encode_ply(record.geometry.vertices_m, record.geometry.faces)


def _glb(record: Record) -> bytes:
    """A glTF binary scene: the completed object mesh and each grasp's hand mesh, object frame."""
    import trimesh

    scene = trimesh.Scene()
    scene.add_geometry(
        trimesh.Trimesh(record.geometry.vertices_m, record.geometry.faces, process=False),
        node_name="object",
        geom_name="object",
    )
    for i, grasp in enumerate(record.grasps):
        hand = trimesh.Trimesh(grasp.hand.vertices_m, grasp.hand.faces, process=False)
        hand.visual.face_colors = [230, 180, 150, 255]
        scene.add_geometry(hand, node_name=f"hand_{i}_{grasp.kind}", geom_name=f"hand_{i}")
        palm = trimesh.creation.axis(origin_size=0.004, axis_length=0.03)
        scene.add_geometry(palm, node_name=f"palm_{i}", geom_name=f"palm_{i}", transform=grasp.T_object_palm)
    return scene.export(file_type="glb")


# Exporters by format name (a registry: add a format by adding an entry).
EXPORTERS = {"ply": _ply, "glb": _glb}


def export_record(record: Record, fmt: str, path: Path) -> Path:
    """Write ``record`` in format ``fmt`` (a key of :data:`EXPORTERS`) to ``path``."""
    try:
        exporter = EXPORTERS[fmt]
    except KeyError:
        raise InputError(f"export format {fmt!r}: choose one of {', '.join(EXPORTERS)}") from None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(exporter(record))
    return path
