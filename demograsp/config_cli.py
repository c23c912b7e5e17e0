"""``demograsp config dump``: every package's typed config defaults (or a file's effective values)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demograsp.cligroup import add_group

__all__ = ["register"]


def _dump(args: argparse.Namespace) -> int:
    from demograsp.config import config_roots, load_config
    from demograsp.errors import NotFoundError

    roots = config_roots()
    if args.package and args.package not in roots:
        raise NotFoundError(f"no config for package {args.package!r}; packages: {', '.join(roots)}")
    chosen = {args.package: roots[args.package]} if args.package else roots
    values = {name: load_config(cls, name, args.config).model_dump(mode="json") for name, cls in chosen.items()}
    if args.format == "json":
        print(json.dumps(values, indent=2))
    else:
        print(_toml(values))
    return 0


def _toml_value(value) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return '""'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def _toml(values: dict, prefix: str = "") -> str:
    """Nested dicts as TOML tables (what ``--config FILE`` reads back)."""
    scalars = {k: v for k, v in values.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in values.items() if isinstance(v, dict)}
    lines = [f"[{prefix}]"] if prefix and scalars else []
    # TOML has no null: an unset value (None) is shown as a comment, so the dump reads back as the defaults
    lines += [f"# {k} = (unset)" if v is None else f"{k} = {_toml_value(v)}" for k, v in scalars.items()]
    for key, table in tables.items():
        sub = _toml(table, f"{prefix}.{key}" if prefix else key)
        if sub:
            lines += ["", sub] if lines else [sub]
    return "\n".join(lines)


def register(sub: argparse._SubParsersAction) -> None:
    _, group = add_group(sub, "config", "typed configuration of every package")
    dump = group.add_parser(
        "dump",
        help="print every default (TOML, or --format json)",
        description="Print the typed configuration of every package: its defaults, or the "
        "values in effect with --config FILE (or $DEMOGRASP_CONFIG). The output "
        "is itself a valid --config file.",
    )
    dump.add_argument("package", nargs="?", help="only this package (e.g. sim)")
    dump.add_argument("--config", type=Path, default=None, metavar="FILE", help="JSON or TOML config file to apply")
    dump.add_argument("--format", choices=("toml", "json"), default="toml", help="output format (default: toml)")
    dump.set_defaults(func=_dump)
