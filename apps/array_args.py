"""Options and plumbing shared by the array clients (``discover``, ``tile``, ``array``, ``run``).

* ``--port URL`` names the array: a device path (``/dev/ttyACM0``, a pty path
  from ``tilenet sim serve``), ``serial://…``, ``socket://host:port`` or
  ``sim://RxC[?…]`` (an in-process virtual array, run in virtual time unless
  ``realtime=1``).
* Parsers for ``R,C`` coordinates, ``RxC`` sizes and ``R,C=K`` yaw items raise
  ``argparse.ArgumentTypeError``, so a bad value is one line and exit code 2.
* ``--array RxC`` is what the user *expects*; the array's shape is what
  discovery finds (:func:`check_shape`). It is never sent to the tiles.
* :func:`run_client` runs one async client function against the URL on the right
  event loop (:func:`apps.runner.run_async`: Ctrl-C and SIGTERM cancel it, so
  the client's clean-up runs) and turns every expected failure into one line on
  stderr and the exit code of :mod:`apps.exit_codes`: 3 for a port that cannot
  be opened or an array that does not answer, 4 for a refused command (the line
  says what to do, :func:`refusal_line`).
"""

from __future__ import annotations

import argparse
import asyncio
import re
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager

from apps.cli import UsageError
from apps.exit_codes import EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_USAGE
from apps.runner import run_async
from apps.values import number
from firmware_proto.addresses import is_tile_address, tile_coord
from firmware_proto.enums import NackCode
from firmware_proto.link import BadLinkURL, LinkError, scheme_of, split_realtime
from firmware_proto.session import Nacked, RetryPolicy, SessionError
from tilenet.aliases import TileIndex
from tilenet.host import ArrayClient, ArrayTopology

__all__ = [
    "MAX_GRID",
    "add_array_option",
    "add_port_options",
    "add_tile_option",
    "answered_shape",
    "check_shape",
    "coord",
    "fail",
    "grid_size",
    "open_client",
    "refusal_line",
    "retry_for",
    "run_client",
    "yaw_item",
]

#: The largest array the tools handle, rows and columns (coordinates 0..MAX_GRID − 1).
MAX_GRID = 64
#: First reply timeout on a real port (device, pty, socket), s: a host's USB stack and
#: a loaded machine (or a real-time simulator on one) are slower than the wire figures.
REAL_PORT_REPLY_TIMEOUT = 0.2


def coord(text: str) -> TileIndex:
    """``"R,C"`` → (row, col), both 0..63."""
    match = re.fullmatch(r"\s*(\d+)\s*,\s*(\d+)\s*", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"expected ROW,COL (e.g. 0,3), got {text!r}")
    row, col = int(match.group(1)), int(match.group(2))
    if row >= MAX_GRID or col >= MAX_GRID:
        raise argparse.ArgumentTypeError(
            f"ROW and COL must be 0..{MAX_GRID - 1} (arrays are at most "
            f"{MAX_GRID}x{MAX_GRID}), got {text!r}"
        )
    return row, col


def grid_size(text: str) -> tuple[int, int]:
    """``"RxC"`` → (rows, cols), each 1..64."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"expected ROWSxCOLS (e.g. 4x4), got {text!r}")
    rows, cols = int(match.group(1)), int(match.group(2))
    if not (1 <= rows <= MAX_GRID and 1 <= cols <= MAX_GRID):
        raise argparse.ArgumentTypeError(
            f"array size must be 1..{MAX_GRID} x 1..{MAX_GRID}, got {rows}x{cols}"
        )
    return rows, cols


def yaw_item(text: str) -> tuple[TileIndex, int]:
    """``"R,C=K"`` → ((row, col), quarter turns 0..3)."""
    match = re.fullmatch(r"\s*(\d+)\s*,\s*(\d+)\s*=\s*(\d)\s*", text)
    if match is None or int(match.group(3)) > 3:
        raise argparse.ArgumentTypeError(
            f"expected ROW,COL=K with K quarter turns 0..3 (e.g. 1,2=1), got {text!r}"
        )
    return (int(match.group(1)), int(match.group(2))), int(match.group(3))


def add_array_option(
    p: argparse.ArgumentParser, *, default: tuple[int, int] | None, help: str | None = None
) -> None:
    """``--array RxC``: the array size (:func:`grid_size`)."""
    if help is None:
        help = f"size ({default[0]}x{default[1]})" if default is not None else "array size"
    p.add_argument("--array", type=grid_size, default=default, metavar="RxC", help=help)


def add_tile_option(
    p: argparse.ArgumentParser,
    flag: str,
    *,
    help: str,
    default: TileIndex | None = (0, 0),
    repeat: bool = False,
) -> None:
    """An ``R,C`` tile coordinate option (:func:`coord`); ``repeat``: a list, one per use."""
    if repeat:
        p.add_argument(flag, type=coord, action="append", default=[], metavar="R,C", help=help)
    else:
        p.add_argument(flag, type=coord, default=default, metavar="R,C", help=help)


def add_port_options(p: argparse.ArgumentParser, *, timeout_s: float = 30.0) -> None:
    """``--port`` (required), ``--array``, ``--root``, ``--root-yaw``, ``--reply-timeout``,
    ``--timeout`` (default ``timeout_s``, s: the whole command's time)."""
    p.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="the array: /dev/ttyACM0, a pty path, socket://HOST:PORT or sim://4x4",
    )
    add_array_option(
        p,
        default=None,
        help="the size you expect; checked against what answers (default: what answers)",
    )
    add_tile_option(
        p,
        "--root",
        default=None,
        help="coordinate of the tile on the USB cable (default 0,0, or as already enumerated)",
    )
    p.add_argument(
        "--root-yaw",
        type=int,
        choices=range(4),
        default=0,
        metavar="K",
        help="mounting yaw of the USB tile, quarter turns CCW, 0..3 (default 0)",
    )
    p.add_argument(
        "--reply-timeout",
        type=number(0.0, 10.0, lo_open=True, unit="s", what="a time"),
        default=None,
        metavar="S",
        help="first reply timeout per request, s, then 3 retries x1.5 "
        "(default 0.2 on real ports, the protocol's on sim://)",
    )
    p.add_argument(
        "--timeout",
        type=number(0.0, 1e6, lo_open=True, unit="s", what="a time"),
        default=timeout_s,
        metavar="S",
        help=f"give up after S seconds (default {timeout_s:g})",
    )


def check_root(args: argparse.Namespace) -> None:
    """``--root`` inside ``--array`` when both are given (before any work)."""
    if args.array is not None and args.root is not None:
        rows, cols = args.array
        if not (args.root[0] < rows and args.root[1] < cols):
            raise UsageError(
                f"--root {args.root[0]},{args.root[1]} is outside the {rows}x{cols} --array"
            )


def answered_shape(topo: ArrayTopology) -> tuple[int, int]:
    """(rows, cols) from (0, 0) to the farthest tiles that answered (``topo.tiles``, at
    least one)."""
    return max(r for r, _ in topo.tiles) + 1, max(c for _, c in topo.tiles) + 1


def check_shape(
    topo: ArrayTopology,
    expected: tuple[int, int] | None,
    *,
    root: TileIndex | None,
    exact: bool,
) -> None:
    """Refuse what the tiles that answered contradict (a UsageError, one line).

    * tiles answering outside the ``expected`` size (``--array``);
    * with ``exact``, also an array that spans less than ``expected``;
    * a ``root`` (``--root``, None when not given) under which the tiles do not
      start at (0, 0): the USB tile is not where ``--root`` says in the array.
    """
    if not topo.tiles:
        return
    lo_r = min(r for r, _ in topo.tiles)
    lo_c = min(c for _, c in topo.tiles)
    rows, cols = answered_shape(topo)
    if root is not None and (lo_r, lo_c) != (0, 0):
        at = (root[0] - lo_r, root[1] - lo_c)
        raise UsageError(
            f"--root {root[0]},{root[1]}: the tiles answered at rows {lo_r}..{rows - 1}, "
            f"cols {lo_c}..{cols - 1}, so the USB tile is at {at} of a "
            f"{rows - lo_r}x{cols - lo_c} array (rows and columns count from the "
            f"north-west tile, 0,0); give --root {at[0]},{at[1]}"
        )
    if expected is None:
        return
    er, ec = expected
    if rows > er or cols > ec:
        far = max(topo.tiles, key=lambda rc: (rc[0] >= er or rc[1] >= ec, rc))
        raise UsageError(
            f"--array {er}x{ec} disagrees with the array: tile {far} answered, so it is at "
            f"least {max(rows, er)}x{max(cols, ec)} ({len(topo.tiles)} tiles answered); "
            "leave --array out to use what answers"
        )
    if exact and (rows, cols) != (er, ec):
        raise UsageError(
            f"--array {er}x{ec} disagrees with the array: the tiles that answered span "
            f"{rows}x{cols} ({len(topo.tiles)} tiles); see which are missing with "
            f"tilenet discover --array {er}x{ec}, or leave --array out"
        )


def _sim_grid(url: str) -> tuple[int, int] | None:
    """The (rows, cols) a ``sim://`` URL asks for (None: not one, or malformed: opening
    it then says what is wrong)."""
    from sim.link_scheme import parse_sim_url  # only sim:// URLs need the simulator

    try:
        spec = parse_sim_url(url)
    except LinkError:
        return None
    return spec.rows, spec.cols


def retry_for(url: str, first_timeout_s: float | None = None) -> RetryPolicy:
    """The retry policy for ``url``: ``first_timeout_s`` when given, else
    :data:`REAL_PORT_REPLY_TIMEOUT` on a real port and the protocol's on ``sim://``."""
    if first_timeout_s is None and scheme_of(url) != "sim":
        first_timeout_s = REAL_PORT_REPLY_TIMEOUT
    return RetryPolicy(first_timeout_s=first_timeout_s, min_timeout_s=0.05)


@asynccontextmanager
async def open_client(args: argparse.Namespace, url: str) -> AsyncIterator[ArrayClient]:
    """An :class:`ArrayClient` on ``url`` with the root and grid options of ``args``."""
    sim = scheme_of(url) == "sim"
    grid = args.array or (_sim_grid(url) if sim else None)
    retry = retry_for(url, args.reply_timeout)
    root = args.root if args.root is not None else (0, 0)
    async with ArrayClient.open(
        url, root=root, root_yaw=args.root_yaw, grid=grid, retry=retry
    ) as client:
        yield client


#: What to do about each refusal, after the code (``{port}``: the --port given).
_HINTS: dict[NackCode, str] = {
    NackCode.LATCHED: "its emergency-stop or watchdog latch is set (every tile is latched "
    "once tilenet run ends); clear it with: tilenet array --port {port} resume --all",
    NackCode.UNREACHABLE_POSE: "outside the tile's workspace: lower φ or change r, "
    "or add --saturate to let the tile lower φ",
    NackCode.JOINT_LIMIT: "a joint angle would pass the tile's limits",
    NackCode.STRAIN_LIMIT: "the sheet would stretch too far against a neighbour's target: "
    "move the neighbour first, or choose a closer pose",
    NackCode.NO_ROUTE: "no working path to that tile: see tilenet discover --port {port}",
    NackCode.HOP_LIMIT: "no working path to that tile: see tilenet discover --port {port}",
    NackCode.NOT_ENUMERATED: "the tile has no coordinate yet: tilenet discover --port {port} "
    "enumerates the array",
    NackCode.VERSION_MISMATCH: "the firmware speaks another protocol version: update it "
    "(versions: tilenet discover --port {port})",
    NackCode.SCHEMA_MISMATCH: "the firmware has another message catalogue: update it "
    "(versions: tilenet discover --port {port})",
    NackCode.BUSY: "the tile is busy (e.g. storing a calibration): try again",
    NackCode.NOT_CAPABLE: "this tile's firmware does not implement it",
    NackCode.BAD_VALUE: "a value is out of the tile's range",
    NackCode.NO_STAGED_MOVE: "nothing was staged under that batch",
}


def refusal_line(exc: Nacked, port: str) -> str:
    """``refused: CODE (detail N) by tile (r, c) to Request — what to do``."""
    src = exc.reply.src
    who = f" by tile {tile_coord(src)}" if is_tile_address(src) else ""
    hint = _HINTS.get(exc.code, "")
    text = (
        f"refused: {exc.code.name} (detail {exc.detail}){who} to {type(exc.request.body).__name__}"
    )
    return text + (f" — {hint.format(port=port)}" if hint else "")


def run_client(
    args: argparse.Namespace,
    name: str,
    main: Callable[[ArrayClient], Awaitable[int]],
) -> int:
    """Open ``args.port``, run ``main(client)`` within ``args.timeout`` s, map errors to exits.

    Log lines (an in-process ``sim://`` array's included) go where :func:`apps.cli.main`
    pointed them, stderr at WARNING and above: stdout carries only the command's
    result (``--json`` stays parseable).
    """
    check_root(args)
    url, realtime = split_realtime(args.port)

    async def body() -> int:
        async with asyncio.timeout(args.timeout), open_client(args, url) as client:
            return await main(client)

    try:
        return run_async(body, virtual=not realtime)
    except BadLinkURL as exc:
        return fail(name, f"--port {args.port}: {exc}", EXIT_USAGE)
    except LinkError as exc:
        return fail(name, f"cannot open {args.port}: {exc}", EXIT_UNREACHABLE)
    except Nacked as exc:
        return fail(name, refusal_line(exc, args.port), EXIT_REFUSED)
    except SessionError as exc:
        return fail(name, f"{args.port}: {exc}", EXIT_UNREACHABLE)
    except TimeoutError:
        return fail(name, f"{args.port}: no result within {args.timeout} s", EXIT_UNREACHABLE)


def fail(name: str, message: str, code: int) -> int:
    """Print ``tilenet NAME: error: MESSAGE`` on stderr; return ``code``."""
    one_line = " ".join(message.split())  # a message never spans lines
    print(f"tilenet {name}: error: {one_line}", file=sys.stderr)
    return code
