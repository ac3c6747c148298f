"""``tilenet discover``: enumerate an array and print its topology as a grid.

Makes the USB tile the root (:meth:`~tilenet.host.ArrayClient.enumerate`, which
never sends a grid size), walks GetNeighbours from it, reads each tile's Info
and judges every link (:func:`tilenet.host.build_topology`). ``--array`` is an
expectation: tiles answering outside it refuse it (exit 2), tiles inside it
that do not answer are reported missing (exit 1).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from typing import Any

from apps.array_args import add_port_options, check_shape, run_client
from apps.cli import add_command
from apps.exit_codes import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    EXIT_UNREACHABLE,
    epilog,
)
from apps.values import number
from firmware_proto.addresses import Port, neighbour_coord
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import SCHEMA_FINGERPRINT
from tilenet.host import ArrayClient, ArrayTopology, LinkStatus

_ARROW = {0: "^", 1: "<", 2: "v", 3: ">"}

DESCRIPTION = """\
Enumerate an array from the tile on the USB cable and print its topology.

The grid shows each tile's mounting (the arrow is where the tile's own N faces
in the array: ^ 0, < a quarter turn counter-clockwise, v a half turn, > three
quarters) and each link between neighbours: --- and | up, blank down or
missing, !!! and ! miswired. ?? is a tile inside the grid that did not answer.
Below the grid: the problems found and the firmware versions. --json prints the
same as one JSON document.

The array's size is what answers. --array RxC says what you expect: a tile
answering outside it is an error; tiles inside it that do not answer are listed
as missing.

Examples:
  tilenet discover --port /dev/ttyACM0
  tilenet discover --port sim://4x4 --json

  # a virtual array on a pseudo-terminal, reached by a stable name:
  tilenet sim serve --array 4x4 --link /tmp/tilenet-pty &
  until [ -e /tmp/tilenet-pty ]; do sleep 0.2; done
  tilenet discover --port /tmp/tilenet-pty
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "discover",
        help="enumerate an array and print its topology (coordinates, mounting, links, versions)",
        description=DESCRIPTION,
        epilog=epilog(
            ok="the array is complete and consistent",
            failed="something is missing, down or miswired (listed)",
            uses=(EXIT_OK, EXIT_FAILED, EXIT_UNREACHABLE, EXIT_REFUSED, EXIT_SIGINT, EXIT_SIGTERM),
        ),
    )
    add_port_options(p)
    p.add_argument("--json", action="store_true", help="print the topology as JSON")
    p.add_argument(
        "--settle",
        type=number(0.0, 10.0, unit="s", what="a time"),
        default=0.3,
        metavar="S",
        help="seconds to let enumeration spread before walking, 0..10 (default 0.3)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    async def main(client: ArrayClient) -> int:
        await client.enumerate(settle_s=args.settle)
        topo = await client.discover()
        check_shape(topo, args.array, root=args.root, exact=False)
        if args.json:
            print(json.dumps(topo.to_dict(), indent=2))
        else:
            print(render(topo))
        return EXIT_OK if topo.complete else EXIT_FAILED

    return run_client(args, "discover", main)


def _h_link(topo: ArrayTopology, r: int, c: int) -> str:
    """The 3 characters between (r, c) and (r, c + 1)."""
    return _link_mark(topo, (r, c), Port.E, (r, c + 1), Port.W, ("---", "   ", "!!!"))


def _v_link(topo: ArrayTopology, r: int, c: int) -> str:
    """The character between (r, c) and (r + 1, c)."""
    return _link_mark(topo, (r, c), Port.S, (r + 1, c), Port.N, ("|", " ", "!"))


def _link_mark(
    topo: ArrayTopology,
    a: tuple[int, int],
    da: Port,
    b: tuple[int, int],
    db: Port,
    marks: tuple[str, str, str],
) -> str:
    ok, down, bad = marks
    statuses = []
    for rc, d in ((a, da), (b, db)):
        tile = topo.tiles.get(rc)
        rec = tile.link(d) if tile is not None else None
        statuses.append(rec.status if rec is not None else LinkStatus.DOWN)
    if LinkStatus.MISWIRED in statuses or LinkStatus.UNASSIGNED in statuses:
        return bad
    if all(s is LinkStatus.OK for s in statuses):
        return ok
    return down


def render(topo: ArrayTopology) -> str:
    """The grid and the problem list as text (no colour: it goes to logs too)."""
    rows, cols = topo.grid
    head = f"array {rows}x{cols}, root {topo.root}, {len(topo)} tile(s) answered" + (
        "" if topo.complete else " - PROBLEMS BELOW"
    )
    return "\n".join([head, *_grid_lines(topo), *_problem_lines(topo), *_version_lines(topo)])


def _grid_lines(topo: ArrayTopology) -> list[str]:
    """The tiles with their mounting, and the links between them."""
    rows, cols = topo.grid
    lines = ["      " + "".join(f"c{c:<6d}" for c in range(cols)).rstrip()]
    for r in range(rows):
        cells = []
        for c in range(cols):
            tile = topo.tiles.get((r, c))
            cells.append(f"[{_ARROW[tile.yaw_turns]}{tile.yaw_turns}]" if tile else " ?? ")
            if c < cols - 1:
                cells.append(_h_link(topo, r, c))
        lines.append(f"r{r:<4d} " + "".join(cells))
        if r < rows - 1:
            lines.append("      " + "".join(f" {_v_link(topo, r, c)}     " for c in range(cols)))
    return lines


def _problem_lines(topo: ArrayTopology) -> list[str]:
    """Missing and unreachable tiles, miswired links, links down (not to a missing tile)."""
    lines = [f"missing: tile {rc} did not answer" for rc in topo.missing]
    lines += [
        f"unreachable: 0x{addr:04x} was reported by a neighbour but did not answer"
        for addr in topo.unreachable
    ]
    lines += [
        f"miswired: tile {rc} port {rec.port.name}: {rec.reason}" for rc, rec in topo.miswired
    ]
    missing = set(topo.missing)
    lines += [
        f"down: tile {rc} port {rec.port.name} ({rec.direction.name}): {rec.reason}"
        for rc, rec in topo.down
        if neighbour_coord(rc[0], rc[1], rec.direction) not in missing
    ]
    return lines


def _version_lines(topo: ArrayTopology) -> list[str]:
    """Firmware versions by count; a mismatch with the host's protocol or schema flagged."""
    versions: Counter[tuple[str, int, int]] = Counter()
    for t in topo.tiles.values():
        if t.info is not None:
            versions[(t.info.firmware, t.info.protocol_version, t.info.schema_fingerprint)] += 1
    lines = []
    for (fw, proto, schema), n in sorted(versions.items()):
        ok = proto == PROTOCOL_VERSION and schema == SCHEMA_FINGERPRINT
        mismatch = (
            f"  MISMATCH (host: protocol {PROTOCOL_VERSION}, schema 0x{SCHEMA_FINGERPRINT:08x})"
        )
        lines.append(
            f"firmware: {fw!r} x{n}, protocol {proto}, schema 0x{schema:08x}"
            + ("" if ok else mismatch)
        )
    no_info = [rc for rc, t in topo.tiles.items() if t.info is None]
    if no_info:
        lines.append(f"no Info from: {sorted(no_info)}")
    return lines
