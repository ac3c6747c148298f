"""The exit codes every ``tilenet`` subcommand uses, and the table its ``--help`` ends with.

One table for every subcommand (``docs/cli.md`` shows the same):

====  ===========================================================================
0     done: the target reached, the dry run valid, the array complete, every case
      passed, the command acknowledged
1     the work ran and the answer is no: not reached, the dry run found problems,
      the array incomplete or miswired, a conformance case failed
2     bad arguments or configuration — also an argument the array contradicts
      (``--array`` against what enumeration found, a tile that is not there)
3     cannot reach: the port cannot be opened, the array or the tracker does not
      answer, the link was lost
4     refused: a tile answered with a refusal (Nack); the line says what to do
70    internal error (a bug): its type and message in one line;
      ``TILENET_TRACEBACK=1`` shows the traceback for a report
130   stopped by Ctrl-C (SIGINT); tiles that were moved are left in safe hold
141   stdout was closed early (``tilenet discover | head``); nothing is printed
143   stopped by SIGTERM; as 130
====  ===========================================================================

Every error is one line on stderr, ``tilenet COMMAND: error: …``.
"""

from __future__ import annotations

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERNAL",
    "EXIT_OK",
    "EXIT_PIPE_CLOSED",
    "EXIT_REFUSED",
    "EXIT_SIGINT",
    "EXIT_SIGTERM",
    "EXIT_UNREACHABLE",
    "EXIT_USAGE",
    "epilog",
]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_UNREACHABLE = 3
EXIT_REFUSED = 4
EXIT_INTERNAL = 70
EXIT_SIGINT = 130
EXIT_PIPE_CLOSED = 141
EXIT_SIGTERM = 143

#: (code, what it means) in the order of the table; commands override 0 and 1.
_MEANINGS: tuple[tuple[int, str], ...] = (
    (EXIT_OK, "done"),
    (EXIT_FAILED, "the work ran and the answer is no"),
    (EXIT_USAGE, "bad arguments or configuration (also one the array contradicts)"),
    (EXIT_UNREACHABLE, "cannot reach the port, the array or the tracker"),
    (EXIT_REFUSED, "a tile refused a command (the line says what to do)"),
    (EXIT_INTERNAL, "internal error (a bug; TILENET_TRACEBACK=1 shows where)"),
    (EXIT_SIGINT, "stopped by Ctrl-C; moved tiles left in safe hold"),
    (EXIT_PIPE_CLOSED, "stdout closed early (e.g. piped into head)"),
    (EXIT_SIGTERM, "stopped by SIGTERM; moved tiles left in safe hold"),
)


def epilog(*, ok: str = "", failed: str = "", uses: tuple[int, ...] | None = None) -> str:
    """The exit-code table for one command's ``--help``.

    ``ok`` / ``failed`` say what 0 and 1 mean for this command (1 is left out when
    ``failed`` is empty: the command has no "no" answer); ``uses`` restricts the
    table to the codes the command can return (default: all).
    """
    lines = ["exit status (the same table for every tilenet command, docs/cli.md):"]
    for code, meaning in _MEANINGS:
        if code == EXIT_FAILED and not failed:
            continue
        always = (EXIT_OK, EXIT_USAGE, EXIT_INTERNAL, EXIT_PIPE_CLOSED)
        if uses is not None and code not in uses and code not in always:
            continue
        text = ok if code == EXIT_OK and ok else failed if code == EXIT_FAILED else meaning
        lines.append(f"  {code:>3}  {text}")
    return "\n".join(lines)
