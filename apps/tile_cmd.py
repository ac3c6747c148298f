"""``tilenet tile``: one command to one tile, for bring-up.

An array that is already enumerated is used as it is (:meth:`ArrayClient.attach`:
no re-enumeration of a running array); one that is not is enumerated first.
A ``--tile`` other than the root is looked up by one GetNeighbours walk
(:meth:`ArrayClient.survey`), so a tile that is not there is said so. A command
that moves the tile (``pose``, ``vibrate``) leaves it in safe hold (Hold) when
interrupted by Ctrl-C, SIGTERM or ``--timeout``.
"""

from __future__ import annotations

import argparse
import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

from apps.array_args import add_port_options, add_tile_option, answered_shape, run_client
from apps.cli import UsageError, add_command
from apps.exit_codes import epilog
from apps.runner import note_on_interrupt
from apps.values import integer, wire_value
from firmware_proto import messages as msgs
from firmware_proto.enums import Fault, TileMode
from firmware_proto.messages import ENCODER_COUNTS, Ack
from firmware_proto.session import SessionError
from tilenet.aliases import TileIndex
from tilenet.host import ArrayClient
from tilenet.host import requests as rq
from tilenet.host.requests import TileRequest

_ENCODER_LSB = 2 * math.pi / ENCODER_COUNTS
#: Loop seconds the Hold sent on an interruption may take.
HOLD_ON_INTERRUPT_S = 1.0

DESCRIPTION = """\
Send one command to one tile, for bring-up.

Actions:
  ping [--count N]     round-trip time of each Ping (ms) and the hop count
  pose DELTA PHI R     move to (δ rad, φ rad, r mm) in the array frame; prints the
                       pose taken (φ lowered with --saturate); --wait until it stops
  identify             blink the tile's LED (--seconds S, 0 stops; --all: every tile)
  hold                 safe hold at the measured angles
  stop                 decelerate and hold
  vibrate              oscillate r (--amplitude MM, --frequency HZ; amplitude 0 stops)
  estop [--all]        emergency stop, latched until resume
  resume               clear the emergency-stop and watchdog latches
  state                the tile's mode, pose, joint angles, faults and counters
  calibrate            show the stored encoder calibration; --zero Z1,Z2,Z3 (counts
                       0..16383) and --reversed 1,3 store one; --reference T1,T2,T3
                       (rad) computes the zero under which the legs now read those
                       joint angles (hold the legs at a known posture first)

An array that is already enumerated is used as it is (--enumerate always forces
a new enumeration); a tile that is not in the array is reported as such. A tile
moved by pose or vibrate is left in safe hold if the command is interrupted
(Ctrl-C, SIGTERM, --timeout). Every tile of the array: tilenet array.

Negative values need no '=': tilenet tile --port P pose -1.2 0.2 100

Examples:
  tilenet tile --port /dev/ttyACM0 --tile 0,1 ping --count 5
  tilenet tile --port /dev/ttyACM0 --tile 3,3 pose 0.5 0.2 100 --wait
  tilenet tile --port sim://2x2 --tile 1,1 state
"""

#: Actions that move the tile: held when interrupted.
MOVES = frozenset({"pose", "vibrate"})


def _floats3(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three numbers A,B,C, got {text!r}")
    return values[0], values[1], values[2]


def _counts3(text: str) -> tuple[int, int, int]:
    try:
        values = tuple(int(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(0 <= v < ENCODER_COUNTS for v in values):
        raise argparse.ArgumentTypeError(
            f"expected three encoder counts 0..{ENCODER_COUNTS - 1} as A,B,C, got {text!r}"
        )
    return values[0], values[1], values[2]


def _legs(text: str) -> tuple[bool, bool, bool]:
    try:
        legs = {int(x) for x in text.split(",") if x.strip()}
    except ValueError:
        legs = {0}
    if not legs <= {1, 2, 3}:
        raise argparse.ArgumentTypeError(f"expected leg numbers 1..3 as e.g. 1,3, got {text!r}")
    return (1 in legs, 2 in legs, 3 in legs)


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "tile",
        help="send one bring-up command to one tile (ping, pose, hold, vibrate, estop, state, ...)",
        description=DESCRIPTION,
        epilog=epilog(ok="the command was answered (acknowledged, or the reply printed)"),
    )
    add_port_options(p)
    add_tile_option(p, "--tile", help="the tile (default: the root)", default=None)
    p.add_argument(
        "--enumerate",
        choices=("auto", "always", "never"),
        default="auto",
        help="enumerate first: if the USB tile is not yet (auto), always, or never",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    ping = actions.add_parser("ping", help="round-trip time")
    ping.add_argument(
        "--count", type=integer(1, 10_000), default=1, help="how many pings, 1..10000 (default 1)"
    )
    pose = actions.add_parser("pose", help="move to (δ rad, φ rad, r mm), array frame")
    pose.add_argument(
        "delta", type=wire_value(msgs.SetPose, "delta", what="δ"), help="δ, rad, from +x CCW"
    )
    pose.add_argument(
        "phi",
        type=wire_value(msgs.SetPose, "phi", what="φ"),
        help="φ, rad: polar angle of the end-effector centre (the plate tilts 2φ)",
    )
    pose.add_argument("r", type=wire_value(msgs.SetPose, "r", what="r"), help="r, mm")
    pose.add_argument("--saturate", action="store_true", help="lower φ instead of refusing")
    pose.add_argument("--wait", action="store_true", help="wait until the move ends")
    ident = actions.add_parser("identify", help="blink the tile's LED so you can find it")
    ident.add_argument(
        "--seconds",
        type=wire_value(msgs.Identify, "seconds", what="seconds"),
        default=5.0,
        help="how long, s, 0..600 (default 5; 0 stops)",
    )
    ident.add_argument("--all", action="store_true", help="every tile (broadcast)")
    actions.add_parser("hold", help="safe hold at the measured angles")
    actions.add_parser("stop", help="decelerate at acc_max and hold")
    vib = actions.add_parser("vibrate", help="oscillate r (amplitude 0 stops)")
    vib.add_argument(
        "--amplitude",
        type=wire_value(msgs.Vibrate, "amplitude", what="amplitude"),
        default=10.0,
        help="mm, 0..100 (default 10)",
    )
    vib.add_argument(
        "--frequency",
        type=wire_value(msgs.Vibrate, "frequency", what="frequency"),
        default=10.0,
        help="Hz, 0..100 (default 10)",
    )
    estop = actions.add_parser("estop", help="emergency stop (latched until resume)")
    estop.add_argument("--all", action="store_true", help="every tile (broadcast)")
    actions.add_parser("resume", help="clear the emergency-stop and watchdog latches")
    actions.add_parser("state", help="print the tile's StateReport")
    cal = actions.add_parser("calibrate", help="show or store the encoder calibration")
    how = cal.add_mutually_exclusive_group()
    how.add_argument("--zero", type=_counts3, metavar="Z1,Z2,Z3", help="zero counts to store")
    how.add_argument(
        "--reference",
        type=_floats3,
        metavar="T1,T2,T3",
        help="the legs are now at these joint angles (rad): compute and store the zero",
    )
    cal.add_argument(
        "--reversed", type=_legs, default=None, metavar="LEGS", help="reversed legs, e.g. 1,3"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    calibrate = args.action == "calibrate"
    if calibrate and args.reversed is not None and args.zero is None and args.reference is None:
        raise UsageError("--reversed needs --zero or --reference")

    async def main(client: ArrayClient) -> int:
        await _ensure_enumerated(client, args.enumerate, args.root)
        tile = args.tile or client.root
        if tile != client.root:
            await _check_tile(client, tile)
        work = ACTIONS[args.action](client, tile, args)
        if args.action in MOVES:
            return await _held_if_interrupted(client, tile, work)
        return await work

    return run_client(args, "tile", main)


async def _ensure_enumerated(client: ArrayClient, mode: str, root: TileIndex | None) -> None:
    """Enumerate unless the array already is (``auto``) under the ``--root`` asked for."""
    if mode == "never":
        client.session.root = client.address(client.root)
        return
    if mode == "auto" and await client.attach() and root in (None, client.root):
        return
    if root is not None:
        client.root = root
    await client.enumerate(settle_s=0.3)


async def _check_tile(client: ArrayClient, tile: TileIndex) -> None:
    """Say so when ``tile`` is not in the array (one GetNeighbours walk, no enumeration)."""
    topo = await client.survey()
    if tile in topo.tiles:
        return
    rows, cols = answered_shape(topo)
    if tile[0] >= rows or tile[1] >= cols:
        raise UsageError(
            f"--tile {tile[0]},{tile[1]}: there is no tile {tile} in this {rows}x{cols} "
            f"array (rows 0..{rows - 1}, cols 0..{cols - 1}; {len(topo.tiles)} tiles answer)"
        )
    raise SessionError(
        f"tile {tile} does not answer: its neighbours have no working link to it "
        "(see tilenet discover)"
    )


async def _held_if_interrupted(client: ArrayClient, tile: TileIndex, work: Awaitable[int]) -> int:
    """Run ``work`` (a motion action); if it is cancelled, Hold ``tile`` and say so."""
    try:
        return await work
    except asyncio.CancelledError:
        try:
            async with asyncio.timeout(HOLD_ON_INTERRUPT_S):
                await client.hold(tile)
        except (SessionError, TimeoutError) as exc:
            note_on_interrupt(f"tile {tile} did not acknowledge Hold ({exc})")
        else:
            note_on_interrupt(f"tile {tile} left in safe hold")
        raise


async def _ping(client: ArrayClient, tile: TileIndex, args: argparse.Namespace) -> int:
    for i in range(args.count):
        pong, rtt = await client.ping(tile, nonce=i)
        print(
            f"pong from {tile}: nonce {pong.nonce}, {pong.request_hops} hop(s), {rtt * 1e3:.3f} ms"
        )
    return 0


async def _pose(client: ArrayClient, tile: TileIndex, args: argparse.Namespace) -> int:
    taken = await client.set_pose(tile, (args.delta, args.phi, args.r), saturate=args.saturate)
    sat = " (saturated: φ lowered)" if taken.saturated else ""
    print(
        f"pose taken by {tile}: δ {taken.delta:.4f} rad, φ {taken.phi:.4f} rad, "
        f"r {taken.r:.2f} mm{sat}"
    )
    if args.wait:
        await asyncio.sleep(0.05)
        while True:  # poll: the tile has no "move done" notification
            state = await client.state(tile)
            if not state.moving:
                break
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.2)  # the legs lag the setpoint profile by a few ms
        state = await client.state(tile)
        print(f"reached: δ {state.delta:.4f} rad, φ {state.phi:.4f} rad, r {state.r:.2f} mm")
    return 0


#: The acknowledged one-shot commands, as request values (:mod:`tilenet.host.requests`).
_SIMPLE: dict[str, Callable[[TileIndex, argparse.Namespace], TileRequest[Ack]]] = {
    "hold": lambda tile, _: rq.hold(tile),
    "stop": lambda tile, _: rq.stop(tile),
    "resume": lambda tile, _: rq.resume(tile),
    "estop": lambda tile, _: rq.estop(tile),
    "vibrate": lambda tile, args: rq.vibrate(tile, args.amplitude, args.frequency),
    "identify": lambda tile, args: rq.identify(tile, args.seconds),
}

_BROADCAST_NOTE = {
    "estop": "emergency stop broadcast to every tile (not acknowledged)",
    "identify": "identify broadcast to every tile (not acknowledged)",
}


async def _simple(client: ArrayClient, tile: TileIndex, args: argparse.Namespace) -> int:
    if args.action in _BROADCAST_NOTE and args.all:
        if args.action == "estop":
            await client.estop(None)
        else:
            await client.identify(None, args.seconds)
        print(_BROADCAST_NOTE[args.action])
        return 0
    await client.request(_SIMPLE[args.action](tile, args))
    print(f"{args.action}: acknowledged by {tile}")
    return 0


async def _state(client: ArrayClient, tile: TileIndex, args: argparse.Namespace) -> int:
    s = await client.state(tile)
    faults = [str(f.name) for f in Fault if f and s.faults & f] or ["none"]
    print(
        f"tile {tile}: mode {TileMode(s.mode).name}, moving {s.moving}, faults {', '.join(faults)}"
    )
    print(f"  pose (array frame): δ {s.delta:.4f} rad, φ {s.phi:.4f} rad, r {s.r:.2f} mm")
    print("  joint target   (rad): " + ", ".join(f"{x:.4f}" for x in s.joint_target))
    print("  joint measured (rad): " + ", ".join(f"{x:.4f}" for x in s.joint_measured))
    errors = sum(s.decode_errors)
    print(f"  executed {s.executed}, route drops {s.route_drops}, decode errors {errors}")
    return 0


async def _calibrate(client: ArrayClient, tile: TileIndex, args: argparse.Namespace) -> int:
    if args.zero is None and args.reference is None:
        cal = await client.calibration(tile)
        rev = [i + 1 for i, r in enumerate(cal.reversed) if r] or "none"
        print(
            f"tile {tile}: zero counts {list(cal.zero)}, reversed legs {rev}, "
            f"persisted {cal.persisted}"
        )
        return 0
    if args.zero is not None:
        zero: tuple[int, int, int] = args.zero
        reversed_ = args.reversed or (False, False, False)
    else:
        cal = await client.calibration(tile)
        state = await client.state(tile)
        reversed_ = args.reversed if args.reversed is not None else tuple(cal.reversed)
        zero = _zero_for_reference(
            cal.zero, cal.reversed, state.joint_measured, args.reference, reversed_
        )
    await client.set_calibration(tile, zero, reversed_)
    print(
        f"calibration stored on {tile}: zero counts {list(zero)}, "
        f"reversed legs {[i + 1 for i, r in enumerate(reversed_) if r] or 'none'}"
    )
    return 0


def _zero_for_reference(
    old_zero: tuple[int, ...],
    old_reversed: tuple[bool, ...],
    measured: tuple[float, ...],
    reference: tuple[float, float, float],
    new_reversed: tuple[bool, ...],
) -> tuple[int, int, int]:
    """Zero counts under which the raw readings behind ``measured`` read as ``reference``.

    raw = zero_old + dir_old·θ_measured (encoder counts, mod one turn);
    zero_new = raw − dir_new·θ_reference.
    """
    out = []
    for z, rev_old, th, ref, rev_new in zip(
        old_zero, old_reversed, measured, reference, new_reversed, strict=True
    ):
        raw = z * _ENCODER_LSB + (-1.0 if rev_old else 1.0) * th
        new = raw - (-1.0 if rev_new else 1.0) * ref
        out.append(round(new / _ENCODER_LSB) % ENCODER_COUNTS)
    return out[0], out[1], out[2]


ACTIONS = {
    "ping": _ping,
    "pose": _pose,
    "hold": _simple,
    "stop": _simple,
    "vibrate": _simple,
    "identify": _simple,
    "estop": _simple,
    "resume": _simple,
    "state": _state,
    "calibrate": _calibrate,
}
