"""The ``tilenet`` console script: one argparse parser, one module per subcommand.

Each subcommand module exposes ``register(subparsers)`` which adds its parser and
sets ``func`` (``(argparse.Namespace) -> int``) as the parser default. Usage
errors exit with code 2 and a one-line message, as argparse does.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

# Subcommand modules, in the order they appear in --help.
COMMANDS: tuple[str, ...] = (
    "apps.workspace_cmd",
    "apps.discover_cmd",
    "apps.tile_cmd",
    "apps.sim_cmd",
    "apps.run_cmd",
    "apps.sweep_cmd",
    "apps.conformance_cmd",
)


class UsageError(Exception):
    """A bad option value found after parsing; reported in one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit code 2).

    argparse prints the whole usage block before the message; on a terminal full
    of output the line that matters is then easy to miss. ``--help`` still shows
    everything. Subparsers inherit the class.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_command(
    subparsers: Any, name: str, *, help: str, doc: str | None
) -> argparse.ArgumentParser:
    """Add subcommand ``name`` whose ``--help`` shows ``doc`` (its module docstring) as written."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=help, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="tilenet", description="Tools for an interconnected robotic tile array."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        parser.exit(2, f"tilenet {args.command}: error: {exc}\n")
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
