"""The ``demograsp`` command: one entry point, subcommands registered by each package.

Every package exposes ``register(subparsers)`` in a light ``cli`` module (no heavy imports
at module level), so ``demograsp ... --help`` answers instantly. The packages declare those
functions as entry points of the group ``demograsp.commands`` (pyproject.toml), so this
shared core finds them without importing any process package by name. Handlers return an exit
code; a :class:`~demograsp.errors.DemoGraspError` is a user mistake: its message is printed
and the exit status is 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys

from demograsp import __version__
from demograsp.errors import DemoGraspError

__all__ = ["main", "build_parser", "COMMAND_GROUP", "command_registrars"]

COMMAND_GROUP = "demograsp.commands"
# Help order of the top-level commands; others follow by name.
_ORDER = ("teach", "teacher", "library", "grasper", "sim", "demo", "config")


def command_registrars() -> list:
    """The ``register(subparsers)`` entry points of group ``demograsp.commands``, in help order."""
    from importlib.metadata import entry_points

    eps = {ep.name: ep for ep in entry_points(group=COMMAND_GROUP)}
    names = sorted(eps, key=lambda n: (_ORDER.index(n) if n in _ORDER else len(_ORDER), n))
    return [eps[n] for n in names]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demograsp",
        description="DemoGrasp: teach a robot to grasp an object from one human demonstration.",
    )
    parser.add_argument("--version", action="version", version=f"demograsp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for ep in command_registrars():
        ep.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        # A command group without a subcommand: show its help.
        (getattr(args, "group_parser", None) or parser).print_help()
        return 2
    try:
        return int(func(args) or 0)
    except DemoGraspError as exc:
        print(f"demograsp {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
