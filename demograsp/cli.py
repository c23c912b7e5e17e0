"""The ``demograsp`` command: one entry point, subcommands registered by each package.

Every package exposes ``register(subparsers)`` in a light ``cli`` module (no heavy imports
at module level), so ``demograsp ... --help`` answers instantly. Handlers return an exit
code; a :class:`~demograsp.errors.DemoGraspError` is a user mistake: its message is printed
and the exit status is 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from demograsp import __version__
from demograsp.errors import DemoGraspError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

# Top-level command groups, by the module whose register() adds them (order = help order).
COMMAND_MODULES = (
    "teacher.cli",
    "library.cli",
    "grasper.cli",
    "sim.cli",
    "demograsp.demo",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demograsp",
        description="DemoGrasp: teach a robot to grasp an object from one human demonstration.",
    )
    parser.add_argument("--version", action="version", version=f"demograsp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(sub)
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
