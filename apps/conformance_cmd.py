"""``tilenet conformance --port URL``: judge a tile endpoint against docs/protocol.md.

Runs the cases of :mod:`firmware_proto.conformance` (the same ones the pytest
plugin runs) and prints one line per case, with a progress bar on a terminal
(:mod:`apps.progress`). An endpoint that cannot be set up — a port that does not
open, a USB tile that does not answer — is one line and exit 3, not one error
per case (:class:`_Lines`).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from typing import Any

from apps.array_args import grid_size
from apps.cli import UsageError, add_command
from apps.exit_codes import EXIT_FAILED, EXIT_OK, EXIT_UNREACHABLE, epilog
from apps.progress import ProgressTask, progress_task
from apps.runner import Interrupted, sigterm_as_interrupt
from apps.values import creatable_output_file, integer, number
from firmware_proto import messages as m
from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.junit import write_junit
from firmware_proto.conformance.runner import CaseResult, Outcome, run_suite_sync, select_cases
from firmware_proto.link import LinkError, open_link, scheme_of
from firmware_proto.session import HostSession, SessionError

#: How the runner words a result for a case that never ran because the endpoint
#: could not be set up, or was lost (``firmware_proto.conformance.runner.run_suite``).
ENDPOINT_ERROR_PREFIX = "endpoint: "

DESCRIPTION = """\
Run the protocol conformance suite (docs/conformance.md) against a tile endpoint
and print one line per case: outcome, spec clause, case id, the rule, its
duration; then a summary.

--port takes a device path (/dev/ttyACM0), a pty path (from tilenet sim serve),
socket://host:port or sim://ROWSxCOLS. sim:// endpoints run in virtual time
(durations are simulated seconds) unless the URL carries ?realtime=1.

The same cases under pytest, from a clone (only the suite):
  .venv/bin/pytest --tile-port=/dev/ttyACM0 --pyargs firmware_proto.conformance

Examples:
  tilenet conformance --port /dev/ttyACM0 --junit out/conformance.xml
  tilenet conformance --port sim://4x4 -k 'framing.*'
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "conformance",
        help="run the protocol conformance suite against a tile endpoint",
        description=DESCRIPTION,
        epilog=epilog(
            ok="every case passed (or was skipped)",
            failed="a case failed or could not be judged",
            uses=(EXIT_OK, EXIT_FAILED, EXIT_UNREACHABLE, 130, 143),
        ),
    )
    p.add_argument("--port", metavar="URL", help="endpoint: device path, socket://, sim://RxC")
    p.add_argument(
        "--junit", type=creatable_output_file, metavar="FILE", help="also write JUnit XML"
    )
    p.add_argument(
        "--timeout",
        type=number(0.0, 10.0, lo_open=True, unit="s", what="a time"),
        metavar="S",
        help="first reply timeout in seconds (default: the spec's ack timeout)",
    )
    p.add_argument(
        "--baud", type=integer(1, 100_000_000), metavar="N", help="UART baud for serial devices"
    )
    p.add_argument(
        "--root",
        default="0,0,0",
        metavar="ROW,COL[,YAW]",
        help="coordinate (and yaw, quarter turns) given to the USB tile (default 0,0,0)",
    )
    p.add_argument(
        "--grid",
        type=grid_size,
        metavar="RxC",
        help="optional: the array size expected, checked against what enumeration finds",
    )
    p.add_argument(
        "--time-scale",
        type=number(0.0, 1000.0, lo_open=True, what="a factor"),
        default=1.0,
        metavar="F",
        help="multiply every case's time bound by F (slow hardware)",
    )
    p.add_argument(
        "-k",
        dest="patterns",
        action="append",
        default=[],
        metavar="PATTERN",
        help="run only cases whose id matches (glob or substring); repeatable",
    )
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.set_defaults(func=run)


def _parse_root(text: str) -> tuple[int, int, int]:
    parts = text.split(",")
    try:
        values = [int(x) for x in parts]
    except ValueError:
        raise UsageError(f"--root: expected ROW,COL[,YAW] integers, got {text!r}") from None
    if len(values) == 2:
        values.append(0)
    if len(values) != 3 or not (0 <= values[0] <= 254 and 0 <= values[1] <= 254):
        raise UsageError(f"--root: expected ROW,COL[,YAW] with 0 ≤ ROW, COL ≤ 254, got {text!r}")
    if not 0 <= values[2] <= 3:
        raise UsageError(f"--root: YAW is in quarter turns 0..3, got {values[2]}")
    return values[0], values[1], values[2]


class _Lines:
    """Prints each case's line as it comes; an endpoint error is kept, not repeated.

    Cases that never ran because the endpoint could not be set up (or was lost)
    all carry the same ``endpoint: …`` message: the first is remembered and the
    rest are counted, and the command reports it once.
    """

    def __init__(self, bar: ProgressTask) -> None:
        self.bar = bar
        self.endpoint_error: str | None = None
        self.not_run = 0

    def __call__(self, result: CaseResult) -> None:
        self.bar.advance()
        message = result.message or ""
        if result.outcome is Outcome.ERROR and message.startswith(ENDPOINT_ERROR_PREFIX):
            self.endpoint_error = self.endpoint_error or message.removeprefix(ENDPOINT_ERROR_PREFIX)
            self.not_run += 1
            return
        print(result.line(), flush=True)


def _hold_after_interrupt(options: SuiteOptions) -> str:
    """A case was cut short: broadcast Hold on a fresh link so no tile keeps moving.

    A ``sim://`` endpoint went with the event loop (its agents close in safe hold).
    """
    if scheme_of(options.url) == "sim":
        return "the virtual array closed in safe hold"

    async def hold() -> None:
        async with asyncio.timeout(2.0):
            link = await open_link(options.url)
            try:
                async with HostSession(link) as session:
                    await session.broadcast(m.Hold())
                    await asyncio.sleep(0.05)  # let the frame leave before the link closes
            finally:
                await link.close()

    try:
        asyncio.run(hold())
    except (LinkError, SessionError, OSError, TimeoutError) as exc:
        return f"could not broadcast Hold ({exc}): the tiles may still be moving"
    return "Hold broadcast to every tile"


def run(args: argparse.Namespace) -> int:
    cases = select_cases(args.patterns)
    if args.list:
        for case in cases:
            scope = " (multi-tile)" if case.multi_tile else ""
            print(f"{case.clause:5} {case.id:28} {case.title}{scope}")
        return EXIT_OK
    if not args.port:
        raise UsageError(
            "--port URL is required (e.g. /dev/ttyACM0, socket://host:port, sim://4x4)"
        )
    if not cases:
        raise UsageError(f"no case matches {args.patterns}")
    options = SuiteOptions(
        args.port,
        reply_timeout_s=args.timeout,
        baud=args.baud,
        root=_parse_root(args.root),
        grid=args.grid,
        time_scale=args.time_scale,
    )
    clock = "real time" if options.realtime else "virtual time"
    print(f"conformance: {args.port} ({clock}), {len(cases)} case(s)", flush=True)
    with (
        sigterm_as_interrupt() as signals,
        progress_task("conformance cases", len(cases), plain=False) as bar,
    ):
        lines = _Lines(bar)
        try:
            suite = run_suite_sync(options, cases, on_result=lines)
        except KeyboardInterrupt:
            signum = signals[0] if signals else 2
            raise Interrupted(signum, [_hold_after_interrupt(options)]) from None
    if lines.endpoint_error is not None and lines.not_run == len(cases):
        print(
            f"tilenet conformance: error: {' '.join(lines.endpoint_error.split())}",
            file=sys.stderr,
        )
        return EXIT_UNREACHABLE
    counts = suite.counts()
    shape = f"{suite.shape[0]}×{suite.shape[1]}" if suite.shape else "unknown shape"
    print(
        f"{counts[Outcome.PASSED]} passed, {counts[Outcome.FAILED]} failed, "
        f"{counts[Outcome.ERROR]} errors, {counts[Outcome.SKIPPED]} skipped "
        f"on a {shape} endpoint in {suite.duration_s:.2f} s ({clock})"
    )
    if lines.endpoint_error is not None:
        print(
            f"endpoint lost: {' '.join(lines.endpoint_error.split())} "
            f"({lines.not_run} case(s) not run)"
        )
    if args.junit:
        print(f"JUnit XML: {write_junit(suite, args.junit)}")
    return EXIT_OK if suite.ok else EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    from apps.cli import main

    sys.exit(main(["conformance", *sys.argv[1:]]))
