"""``tilenet check``: the bench bring-up checklist — one tile first, then the whole array.

Walk (checks in :mod:`apps.check_steps`):

1. **links** of the array (a GetNeighbours walk; enumerated first if it is not);
2. every per-tile check on **one tile** (``--tile``, default the USB tile): faults,
   encoder directions, joint limits, calibration store/restore, watchdog, e-stop —
   a tile that fails here is the one to fix before the rest are moved;
3. the same checks on **every other tile**, all tiles at once, check by check.

``--only-tile`` stops after step 2. Each item prints as ``PASS``/``FAIL``/``SKIP``
with its scope and a one-line detail, then a summary line; ``--report FILE``
writes the checklist as JSON (``.json``) or Markdown (``.md``). Tiles are left
holding at the angles they started from, latches cleared; an interrupted check
leaves the tiles in safe hold (Hold).
"""

from __future__ import annotations

import argparse
import asyncio
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apps.array_args import add_port_options, add_tile_option, check_shape, run_client
from apps.check_steps import TILE_CHECKS, CheckItem, check_links, run_tile_check
from apps.cli import UsageError, add_command
from apps.exit_codes import EXIT_FAILED, EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE, epilog
from apps.runner import note_on_interrupt
from apps.values import output_file
from tilenet.aliases import TileIndex
from tilenet.host import ArrayClient

__all__ = ["register", "report_json", "report_markdown"]

#: Default ``--timeout`` of the whole walk, s (it moves every tile, check by check).
CHECK_TIMEOUT_S = 600.0
#: Loop seconds the Hold sent on an interruption may take.
HOLD_ON_INTERRUPT_S = 2.0

DESCRIPTION = """\
Bring-up checklist of a tile and an array on the bench (docs/bringup.md).

Walks the array's links (every tile answers, no link down or miswired), then
one tile (--tile, default the USB tile), then every other tile at once, with
these checks per tile:

  faults              after Resume, no encoder or motor (stall) fault
  encoder directions  each leg moved 0.05 rad: measured change of the same sign,
                      within 25 %
  joint limits        0.05 rad past either limit refused JOINT_LIMIT on each leg;
                      a move to the upper limit never measured beyond it
  calibration         store a calibration one count off, read back, restore
                      (skipped while none is stored)
  watchdog            one Heartbeat, then silence: latched within the timeout;
                      Resume clears it
  e-stop              EmergencyStop latches, SetPose refused, Resume clears it

Every tile is moved (small moves, and to its upper joint limit): keep hands and
objects off the array. Tiles are left holding where they started.

Examples:
  tilenet check --port /dev/ttyACM0 --array 1x1 --report tile-17.md
  tilenet check --port /dev/ttyACM0 --array 4x4 --report bringup.json
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "check",
        help="bring-up checklist: links, encoders, limits, calibration, watchdog, e-stop",
        description=DESCRIPTION,
        epilog=epilog(
            ok="every check passed (or was skipped)",
            failed="a check failed (the FAIL lines say which and why)",
            uses=(EXIT_OK, EXIT_FAILED, EXIT_UNREACHABLE, EXIT_REFUSED, 130, 143),
        ),
    )
    add_port_options(p, timeout_s=CHECK_TIMEOUT_S)  # it moves every tile: more than one command
    add_tile_option(p, "--tile", default=None, help="the tile checked first (default the USB tile)")
    p.add_argument(
        "--only-tile", action="store_true", help="check the links and that one tile only"
    )
    p.add_argument(
        "--report",
        type=output_file,
        default=None,
        metavar="FILE",
        help="also write the checklist to FILE: .json or .md",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.report is not None and args.report.suffix.lower() not in (".json", ".md"):
        raise UsageError(f"--report {args.report}: expected a .json or .md file name")

    async def main(client: ArrayClient) -> int:
        items = await _walk(client, args)
        if args.report is not None:
            _write_report(args.report, args.port, items)
        failed = sum(item.ok is False for item in items)
        return EXIT_FAILED if failed else EXIT_OK

    return run_client(args, "check", main)


async def _walk(client: ArrayClient, args: argparse.Namespace) -> list[CheckItem]:
    if not await client.attach():
        await client.enumerate(settle_s=0.3)
    links = await check_links(client)
    _print([links])
    topo = client.topology
    assert topo is not None
    check_shape(topo, args.array, root=args.root, exact=False)
    first = args.tile if args.tile is not None else client.root
    if first not in topo.tiles:
        raise UsageError(f"--tile {first[0]},{first[1]}: no such tile answered")
    others = [] if args.only_tile else [rc for rc in topo.coords if rc != first]
    items = [links]
    items += await _held_if_interrupted(client, [first], _checks(client, [first]))
    if others:
        items += await _held_if_interrupted(client, others, _checks(client, others))
    _summary(items)
    return items


async def _checks(client: ArrayClient, tiles: Sequence[TileIndex]) -> list[CheckItem]:
    """Every per-tile check in turn; each on all ``tiles`` at once."""
    items: list[CheckItem] = []
    for name, check in TILE_CHECKS:
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(run_tile_check(client, t, name, check)) for t in tiles]
        found = [task.result() for task in tasks]
        _print(found)
        items += found
    return items


async def _held_if_interrupted(
    client: ArrayClient, tiles: Sequence[TileIndex], work: Any
) -> list[CheckItem]:
    try:
        result: list[CheckItem] = await work
        return result
    except asyncio.CancelledError:
        for tile in tiles:
            try:
                async with asyncio.timeout(HOLD_ON_INTERRUPT_S):
                    await client.hold(tile)
                note_on_interrupt(f"tile {tile} left in safe hold")
            except Exception:
                note_on_interrupt(f"tile {tile} did not acknowledge Hold")
        raise


def _print(items: Sequence[CheckItem]) -> None:
    for item in items:
        print(f"{item.outcome.upper():4}  {item.scope:<8}  {item.check:<18}  {item.detail}")


def _summary(items: Sequence[CheckItem]) -> None:
    passed = sum(item.ok is True for item in items)
    failed = sum(item.ok is False for item in items)
    skipped = sum(item.ok is None for item in items)
    print(f"{passed} passed, {failed} failed, {skipped} skipped")


def report_json(port: str, items: Sequence[CheckItem]) -> str:
    """The checklist as JSON text: port, overall result, one object per item."""
    doc = {
        "port": port,
        "result": "fail" if any(item.ok is False for item in items) else "pass",
        "items": [
            {"check": i.check, "scope": i.scope, "outcome": i.outcome, "detail": i.detail}
            for i in items
        ],
    }
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def report_markdown(port: str, items: Sequence[CheckItem]) -> str:
    """The checklist as a Markdown table (``|`` in details escaped)."""
    failed = any(item.ok is False for item in items)
    lines = [
        f"# tilenet check: {port}",
        "",
        f"Result: **{'FAIL' if failed else 'PASS'}**",
        "",
        "| outcome | scope | check | detail |",
        "|---|---|---|---|",
    ]
    for i in items:
        detail = i.detail.replace("|", "\\|")
        lines.append(f"| {i.outcome.upper()} | {i.scope} | {i.check} | {detail} |")
    return "\n".join(lines) + "\n"


def _write_report(path: Path, port: str, items: Sequence[CheckItem]) -> None:
    text = (
        report_json(port, items) if path.suffix.lower() == ".json" else report_markdown(port, items)
    )
    path.write_text(text, encoding="utf-8")
