"""Typed configuration in sections, one place per package (after kiss-icp's ``config/``).

A package's tuning values live in pydantic :class:`Section` models (frozen, unknown keys
refused) gathered in one root model per package (``sim.config.SimConfig``, ...). Code takes
the section it needs as an argument whose default is the section's defaults, so there is
no second copy of a value deeper in the code. A root config is loaded from its defaults,
then a JSON or TOML file (``--config FILE`` or ``$DEMOGRASP_CONFIG``; the file's top-level
key per package, e.g. ``[sim.grasping]``), then explicit overrides.

Packages declare their root models as entry points of the group ``demograsp.config``
(pyproject.toml); ``demograsp config dump`` prints every default.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from demograsp.errors import InputError

__all__ = ["Section", "CONFIG_GROUP", "CONFIG_ENV", "config_roots", "load_config", "read_config_file", "merge"]

CONFIG_GROUP = "demograsp.config"
CONFIG_ENV = "DEMOGRASP_CONFIG"

S = TypeVar("S", bound="Section")


class Section(BaseModel):
    """One section of a typed config: immutable, validated, unknown keys refused."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


def config_roots() -> dict[str, type[Section]]:
    """Every package's root config model, by package name (entry points ``demograsp.config``)."""
    from importlib.metadata import entry_points

    return {ep.name: ep.load() for ep in sorted(entry_points(group=CONFIG_GROUP), key=lambda e: e.name)}


def read_config_file(path: Path) -> dict[str, Any]:
    """A config file as a dict: JSON (``.json``) or TOML (anything else). InputError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"config file {path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import tomllib

            data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(
            f"config file {path}: not valid {'JSON' if path.suffix == '.json' else 'TOML'} ({exc})"
        ) from None
    if not isinstance(data, dict):
        raise InputError(f"config file {path}: the top level must be a table/object of package sections")
    return data


def merge(base: dict, update: dict) -> dict:
    """``base`` with ``update`` merged in, recursively for nested dicts."""
    out = dict(base)
    for key, value in update.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_config(cls: type[S], package: str, path: Path | None = None, overrides: dict | None = None) -> S:
    """A package's root config: defaults, then ``path`` (or ``$DEMOGRASP_CONFIG``), then ``overrides``.

    Args:
        cls: the root model, e.g. ``SimConfig``.
        package: its key in a config file (``"sim"``: the file's ``[sim.*]`` tables).
        path: a JSON/TOML file; None uses ``$DEMOGRASP_CONFIG`` when set.
        overrides: nested dict applied last (e.g. from command-line flags).

    Raises:
        InputError: unreadable file, unknown key or invalid value (the message names it).
    """
    where = path if path is not None else os.environ.get(CONFIG_ENV)
    values: dict = {}
    if where:
        values = read_config_file(Path(where)).get(package, {})
        if not isinstance(values, dict):
            raise InputError(f"config file {where}: '{package}' must be a table of sections")
    values = merge(values, overrides or {})
    try:
        return cls.model_validate(values)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in (package, *first["loc"]))
        source = f"config file {where}" if where else "config"
        raise InputError(f"{source}: {loc}: {first['msg']}") from None
