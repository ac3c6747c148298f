"""``tilenet array``: one command to every tile (or to several) — resume, hold, stop, estop, state.

What an operator needs between runs: after ``tilenet run`` every tile is latched
by its heartbeat watchdog, and ``tilenet array --port P resume --all`` clears
them all. The array is used as it is enumerated (:meth:`ArrayClient.attach`,
then one GetNeighbours walk, :meth:`ArrayClient.survey`: a running array is
never re-enumerated); one that is not enumerated yet is enumerated first.
``estop`` and ``hold`` to every tile are broadcast first (reaching even a tile
the walk did not), then sent to each tile with an acknowledgement.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

from apps.array_args import add_port_options, add_tile_option, answered_shape, run_client
from apps.cli import UsageError, add_command
from apps.exit_codes import EXIT_FAILED, EXIT_OK, epilog
from firmware_proto import messages as m
from firmware_proto.enums import Fault, TileMode
from tilenet.aliases import TileIndex
from tilenet.host import ArrayClient
from tilenet.host import requests as rq
from tilenet.host.requests import TileRequest, Timeout

DESCRIPTION = """\
Send one command to every tile of the array (--all, the default) or to the tiles
named with --tile (repeatable), and say which acknowledged.

Actions:
  resume   clear the emergency-stop and watchdog latches (after tilenet run every
           tile is latched by its watchdog: resume --all before moving one by hand)
  hold     safe hold at the measured angles (broadcast, then to each tile)
  stop     decelerate and hold
  estop    emergency stop, latched until resume (broadcast, then to each tile)
  state    one line per tile: mode, moving, faults (--json: one JSON document)

An array that is already enumerated is used as it is: a running array is never
re-enumerated.

Examples:
  tilenet array --port /dev/ttyACM0 resume --all
  tilenet array --port /dev/ttyACM0 estop
  tilenet array --port /dev/ttyACM0 state --json
"""

#: The acknowledged commands, as request values (:mod:`tilenet.host.requests`).
_COMMANDS: dict[str, Callable[[TileIndex], TileRequest[m.Ack]]] = {
    "resume": rq.resume,
    "hold": rq.hold,
    "stop": rq.stop,
    "estop": rq.estop,
}
#: Broadcast before the per-tile commands: reaches every tile, the walk notwithstanding.
_BROADCAST_FIRST: dict[str, Callable[[], m.Body]] = {"hold": m.Hold, "estop": m.EmergencyStop}


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "array",
        help="one command to every tile: resume, hold, stop, estop, state",
        description=DESCRIPTION,
        epilog=epilog(
            ok="every tile acknowledged (or answered its state)",
            failed="some tile did not acknowledge (listed)",
        ),
    )
    add_port_options(p)
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, text in (
        ("resume", "clear the emergency-stop and watchdog latches"),
        ("hold", "safe hold at the measured angles"),
        ("stop", "decelerate at acc_max and hold"),
        ("estop", "emergency stop (latched until resume)"),
        ("state", "mode, motion and faults of each tile"),
    ):
        a = actions.add_parser(name, help=text)
        a.add_argument("--all", action="store_true", help="every tile that answers (default)")
        add_tile_option(a, "--tile", help="only this tile (repeatable)", repeat=True)
        if name == "state":
            a.add_argument("--json", action="store_true", help="print the states as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.all and args.tile:
        raise UsageError("give --all or --tile, not both")

    async def main(client: ArrayClient) -> int:
        if not await client.attach():
            await client.enumerate(settle_s=0.3)
        tiles = await _chosen_tiles(client, args.tile)
        if args.action == "state":
            return await _states(client, tiles, as_json=args.json)
        return await _command(client, args.action, tiles, every=not args.tile)

    return run_client(args, f"array {args.action}", main)


async def _chosen_tiles(client: ArrayClient, named: list[TileIndex]) -> list[TileIndex]:
    """The tiles that answer the walk, or the ``named`` ones (each must be one of them)."""
    topo = await client.survey()
    if not named:
        return list(topo.coords)
    absent = [t for t in named if t not in topo.tiles]
    if absent:
        rows, cols = answered_shape(topo)
        raise UsageError(
            f"--tile {absent[0][0]},{absent[0][1]}: no such tile answers in this {rows}x{cols} "
            f"array ({len(topo.tiles)} tiles answer)"
        )
    return list(dict.fromkeys(named))


async def _command(client: ArrayClient, action: str, tiles: list[TileIndex], *, every: bool) -> int:
    """``action`` to each of ``tiles``; broadcast first (``hold``, ``estop``) when ``every``."""
    if every and action in _BROADCAST_FIRST:
        await client.broadcast(_BROADCAST_FIRST[action]())
    outcomes = await client.cycle(_COMMANDS[action](t) for t in tiles)
    failed = {t: o for t, o in outcomes.items() if not isinstance(o, m.Ack)}
    print(f"{action}: {len(tiles) - len(failed)} of {len(tiles)} tile(s) acknowledged")
    for tile, outcome in failed.items():
        why = "no reply" if isinstance(outcome, Timeout) else str(outcome)
        print(f"  tile {tile}: {why}")
    return EXIT_FAILED if failed else EXIT_OK


def _faults(bits: int) -> list[str]:
    return [str(f.name) for f in Fault if f and bits & f]


async def _states(client: ArrayClient, tiles: list[TileIndex], *, as_json: bool) -> int:
    outcomes = await client.cycle(rq.state(t) for t in tiles)
    doc: list[dict[str, Any]] = []
    for tile, o in outcomes.items():
        if isinstance(o, m.StateReport):
            doc.append(
                {
                    "tile": list(tile),
                    "mode": TileMode(o.mode).name,
                    "moving": o.moving,
                    "faults": _faults(o.faults),
                    "pose": [o.delta, o.phi, o.r],
                }
            )
        else:
            doc.append(
                {"tile": list(tile), "error": "no reply" if isinstance(o, Timeout) else str(o)}
            )
    if as_json:
        print(json.dumps(doc, indent=2))
    else:
        for d in doc:
            tile = tuple(d["tile"])
            if "error" in d:
                print(f"tile {tile}: {d['error']}")
            else:
                faults = ", ".join(d["faults"]) or "none"
                print(f"tile {tile}: {d['mode']}, moving {d['moving']}, faults {faults}")
    return EXIT_FAILED if any("error" in d for d in doc) else EXIT_OK
