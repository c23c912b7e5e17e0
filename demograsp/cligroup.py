"""Helpers for building subcommand groups the same way in every package."""

from __future__ import annotations

import argparse

__all__ = ["add_group", "add_json_flag", "add_config_flag"]


def add_group(sub: argparse._SubParsersAction, name: str, help: str, description: str | None = None):
    """Add a command group (``demograsp NAME ...``) and return its sub-subparsers."""
    parser = sub.add_parser(name, help=help, description=description or help)
    parser.set_defaults(group_parser=parser)
    return parser, parser.add_subparsers(dest=f"{name}_command", metavar="COMMAND")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON instead of a table")


def add_config_flag(parser: argparse.ArgumentParser) -> None:
    """``--config FILE``: a JSON/TOML file of typed-config overrides (see ``demograsp config dump``)."""
    from pathlib import Path

    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="JSON or TOML config overrides (default: $DEMOGRASP_CONFIG; see `demograsp config dump`)",
    )
