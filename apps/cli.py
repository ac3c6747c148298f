"""The ``tilenet`` console script: one argparse parser, one module per subcommand.

Each subcommand module exposes ``register(subparsers)`` which adds its parser
(:func:`add_command`) and sets ``func`` (``(argparse.Namespace) -> int``) as the
parser default. :func:`main` is the one place that turns what goes wrong into
an exit code and one line on stderr (:mod:`apps.exit_codes`): usage errors
(argparse's and :class:`UsageError`, both as ``SystemExit(2)``) 2, Ctrl-C 130 and SIGTERM 143
(:class:`apps.runner.Interrupted`), a closed stdout 141, and anything
unexpected 70 with the exception's type and message — never a traceback
(``TILENET_TRACEBACK=1`` shows it, for a bug report). It is also the one place
that points the runtime's log lines (structlog) at stderr, WARNING and above,
before any subcommand runs: stdout carries only the command's result. A
subcommand with its own log options (``run --log-json``, ``sim run --log``)
configures logging again.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn, TypeVar

from apps.exit_codes import EXIT_INTERNAL, EXIT_PIPE_CLOSED, EXIT_SIGINT, EXIT_USAGE
from apps.logs import configure_logging

E = TypeVar("E", bound=BaseException)

# Subcommand modules, in the order they appear in --help.
COMMANDS: tuple[str, ...] = (
    "apps.workspace_cmd",
    "apps.discover_cmd",
    "apps.tile_cmd",
    "apps.array_cmd",
    "apps.check_cmd",
    "apps.sim_cmd",
    "apps.run_cmd",
    "apps.calibrate_cmd",
    "apps.sweep_cmd",
    "apps.conformance_cmd",
    "apps.view_cmd",
)

#: What argparse takes for a negative value rather than an option: a number with an
#: optional exponent, or a comma-separated list of them (``-130.5,130.5``, ``-1e308``,
#: ``-inf``), so ``--start -130.5,130.5`` works without ``--start=``.
_NEGATIVE_VALUE = re.compile(
    r"^-(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|infinity|nan)"
    r"(?:\s*,\s*-?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|infinity|nan))*$",
    re.IGNORECASE,
)


class UsageError(Exception):
    """A bad option value found after parsing; reported in one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit code 2).

    argparse prints the whole usage block before the message; on a terminal full
    of output the line that matters is then easy to miss. ``--help`` still shows
    everything. Negative numbers and lists of them are values, not options.
    Subparsers inherit the class.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_command(
    subparsers: Any,
    name: str,
    *,
    help: str,
    description: str | None = None,
    epilog: str | None = None,
    full_name: str | None = None,
    doc: str | None = None,
) -> argparse.ArgumentParser:
    """Add subcommand ``name``; its ``--help`` shows ``description`` and ``epilog`` as written.

    ``full_name`` (default ``name``) is how error lines name it (``sim serve``).
    ``doc`` (a module docstring, the older form) stands in for a missing
    ``description``, its reStructuredText markup removed (:func:`plain_text`).
    """
    if description is None and doc is not None:
        description = plain_text(doc)
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=help,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(command_name=full_name or name, command_parser=parser)
    return parser


_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")


def plain_text(doc: str) -> str:
    """reStructuredText as a terminal shows it: ````x```` and roles (``:func:`x```) → x,
    a literal-block ``::`` → ``:``."""
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], doc)
    text = text.replace("``", "")
    return re.sub(r"::(\s*\n)", r":\1", text)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="tilenet",
        description="Tools for an interconnected robotic tile array.",
        epilog="Every command's --help ends with its exit codes; docs/cli.md has them all.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # said by the subcommand that was given them, not by the top level
        getattr(args, "command_parser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    name = getattr(args, "command_name", args.command)
    configure_logging(level=logging.WARNING)
    try:
        return int(args.func(args))
    except BaseException as exc:  # every way out becomes one line and a code
        return _report(name, exc)


def _report(name: str, exc: BaseException) -> int:
    from apps.runner import Interrupted

    if isinstance(exc, SystemExit):
        raise exc
    found = first_exception(exc, (UsageError, Interrupted, BrokenPipeError, KeyboardInterrupt))
    if isinstance(found, UsageError):  # as argparse's own usage errors: SystemExit(2)
        raise SystemExit(_line(name, f"error: {found}", EXIT_USAGE)) from None
    if isinstance(found, Interrupted):
        return _line(name, found.line(), found.exit_code)
    if isinstance(found, KeyboardInterrupt):
        return _line(name, "stopped (SIGINT)", EXIT_SIGINT)
    if isinstance(found, BrokenPipeError):
        _silence_stdout()
        return EXIT_PIPE_CLOSED
    if os.environ.get("TILENET_TRACEBACK") or not isinstance(exc, Exception):
        raise exc
    leaf = first_exception(exc, (Exception,)) or exc
    return _line(
        name,
        f"internal error: {type(leaf).__name__}: {leaf} "
        "(a bug: TILENET_TRACEBACK=1 shows where, for a report)",
        EXIT_INTERNAL,
    )


def first_exception(exc: BaseException, types: type[E] | tuple[type[E], ...]) -> E | None:
    """``exc``, or the first exception of ``types`` inside (nested) exception groups
    (a TaskGroup's); None when there is none."""
    if isinstance(exc, BaseExceptionGroup):
        for inner in exc.exceptions:
            found = first_exception(inner, types)
            if found is not None:
                return found
        return None
    return exc if isinstance(exc, types) else None


def _line(name: str, text: str, code: int) -> int:
    try:
        one_line = " ".join(text.split())  # a message never spans lines
        print(f"tilenet {name}: {one_line}", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed too: the code is all that is left
        pass
    return code


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null so the interpreter's final flush
    does not raise again (the recipe of Python's signal module documentation)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":
    # ``python -m apps.cli``: run the imported module's main, not this __main__ copy,
    # so that the exception classes the subcommands raise are the ones caught here.
    from apps.cli import main as _main

    sys.exit(_main())
