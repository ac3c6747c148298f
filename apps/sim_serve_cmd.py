"""``tilenet sim serve``: a virtual array in real time behind a pseudo-terminal — and,
with ``--object``, the surface physics on it and a simulated Motive streaming the object.

The array (:class:`sim.virtual_array.VirtualArray`) runs on the wall clock; its
USB port is a pty (:class:`sim.pty_bridge.PtyBridge`) that any client opens
like hardware. With ``--object KIND``:

* the surface physics (:func:`sim.physics.make_physics`) holds the object, placed
  at ``--start``, and a :class:`sim.surface_loop.SurfaceLoop` feeds it the
  motors' true plate poses (``array.poses(measured=False)``) at 100 Hz;
* a :class:`sim.motive.SimulatedMotive` streams the object as rigid body
  ``--object-id`` at 120 Hz, NatNet 3.0 (Motive 2.1's layout) multicast to the
  standard group from ``127.0.0.1``, answering connect and server-info on the
  command port ``--motive-port`` (1510, Motive's; the data port is the next
  one, 1511 by default) — so ``tilenet run --port PTY --tracker
  natnet://127.0.0.1`` takes the whole real path: pty, UDP, real time.

stdout: the pty path on the first line, then (``--object``) the ``natnet://``
URL that reaches the simulated Motive. stderr: a line on start, a summary on
exit. Every tile is left in safe hold on exit.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import re
import signal
import sys
from pathlib import Path
from typing import Any

from apps.array_args import add_array_option, add_tile_option, fail, yaw_item
from apps.cli import UsageError, add_command, first_exception
from apps.exit_codes import EXIT_UNREACHABLE, epilog
from apps.values import integer, number, point

__all__ = ["register_serve"]

OBJECTS = ("cube", "puck", "sphere", "tetrahedron")
#: Motive's own command port; its data port is the next one.
MOTIVE_COMMAND_PORT = 1510

DESCRIPTION = """\
Run a virtual array in real time and expose its USB port on a pseudo-terminal.
The pty's path is printed on the first line of stdout; open it with any tool
that talks to a USB-attached array (tilenet discover, tile, array, run,
conformance). Serves until Ctrl-C, SIGTERM or --duration; every tile is left in
safe hold and a summary goes to stderr.

With --object the surface physics runs on the served array with that object on
it (at --start), and a simulated OptiTrack Motive streams the object as NatNet
frames on this host, answering connect and server-info like Motive: the second
stdout line is the tracker URL for tilenet run. The Motive ports are 1510 and
1511 as the real one's; on a shared machine give --motive-port.

Examples:
  tilenet sim serve --array 4x4 --link /tmp/tilenet-pty &
  until [ -e /tmp/tilenet-pty ]; do sleep 0.2; done
  tilenet discover --port /tmp/tilenet-pty

  # a rehearsal of tilenet run without a lab: the object is a simulated cube
  tilenet sim serve --array 4x4 --object cube --start=-130.5,130.5 --link /tmp/tilenet-pty &
  until [ -e /tmp/tilenet-pty ]; do sleep 0.2; done
  tilenet run --port /tmp/tilenet-pty --tracker natnet://127.0.0.1 --object-id 1 \\
      --target 130.5,-130.5
"""


def register_serve(sim_sub: Any) -> None:
    s = add_command(
        sim_sub,
        "serve",
        help="run a virtual array in real time behind a pseudo-terminal; print its path",
        description=DESCRIPTION,
        epilog=epilog(ok="served until stopped", uses=(0, EXIT_UNREACHABLE)),
        full_name="sim serve",
    )
    add_array_option(s, default=(4, 4))
    s.add_argument(
        "--seed", type=integer(0, 2**32 - 1), default=0, metavar="N", help="fault seed (0)"
    )
    s.add_argument(
        "--baud",
        type=number(0.0, 1e8, lo_open=True, unit="bit/s", what="a rate"),
        default=1e6,
        metavar="BIT/S",
        help="tile-to-tile UART bit/s (default 1e6)",
    )
    s.add_argument(
        "--byte-error-rate",
        type=number(0.0, 1.0, what="a probability"),
        default=0.0,
        metavar="P",
        help="probability a byte is corrupted on every tile-to-tile link, 0..1 (default 0)",
    )
    s.add_argument(
        "--yaw",
        type=yaw_item,
        action="append",
        default=[],
        metavar="R,C=K",
        help="mount tile (R,C) rotated K quarter turns CCW (repeatable)",
    )
    add_tile_option(s, "--missing", help="leave tile (R,C) out (repeatable)", repeat=True)
    s.add_argument(
        "--inject-fault",
        type=fault_item,
        action="append",
        default=[],
        metavar="R,C:LEG=KIND",
        help="inject a motor fault into leg 0..2 of tile (R,C) at start: KIND encoder "
        "(invalid readings), encoder-jump or stall (repeatable)",
    )
    add_tile_option(s, "--usb-tile", help="the tile the USB cable is plugged into (default 0,0)")
    s.add_argument(
        "--own-loops",
        action="store_true",
        help="one setpoint-loop task per tile instead of one shared ticker (slower)",
    )
    s.add_argument(
        "--link",
        type=Path,
        default=None,
        metavar="PATH",
        help="also make PATH a symlink to the pty (a stable name; removed on exit)",
    )
    s.add_argument(
        "--duration",
        type=number(0.0, 1e7, lo_open=True, unit="s", what="a time"),
        default=None,
        metavar="S",
        help="stop after S seconds (default: serve until Ctrl-C)",
    )
    _add_object_options(s)
    s.set_defaults(func=run_serve)


def _add_object_options(s: argparse.ArgumentParser) -> None:
    """``--object``, ``--start``, ``--object-id``, ``--physics``, ``--motive-port``."""
    g = s.add_argument_group("simulated object and Motive")
    g.add_argument("--object", choices=OBJECTS, default=None, help="put this object on the array")
    g.add_argument(
        "--start",
        type=point,
        default=None,
        metavar="X,Y",
        help="where, mm array frame (default: tile (0,0)'s centre)",
    )
    g.add_argument(
        "--object-id",
        type=integer(1, 2**31 - 1),
        default=1,
        metavar="N",
        help="its rigid-body id (1)",
    )
    g.add_argument(
        "--physics",
        choices=("25d", "sheet", "mujoco"),
        default="25d",
        help="surface physics backend (25d)",
    )
    g.add_argument(
        "--motive-port",
        type=integer(1, 65534),
        default=MOTIVE_COMMAND_PORT,
        metavar="PORT",
        help="the simulated Motive's command port; data goes to PORT+1 (default 1510)",
    )


_FAULT_ITEM = re.compile(r"\s*(\d+)\s*,\s*(\d+)\s*:\s*(\d)\s*=\s*([a-zA-Z-]+)\s*")


def fault_item(text: str) -> tuple[tuple[int, int], int, Any]:
    """``"R,C:LEG=KIND"`` → ((row, col), leg 0..2, MotorFaultKind)."""
    from sim.motors_faults import parse_kind

    match = _FAULT_ITEM.fullmatch(text)
    if match is None or int(match.group(3)) > 2:
        raise argparse.ArgumentTypeError(
            f"expected ROW,COL:LEG=KIND with LEG 0..2 and KIND encoder, encoder-jump or "
            f"stall (e.g. 1,1:2=stall), got {text!r}"
        )
    try:
        kind = parse_kind(match.group(4))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return (int(match.group(1)), int(match.group(2))), int(match.group(3)), kind


def _array_config(args: argparse.Namespace) -> Any:
    from sim.bus import FaultModel
    from sim.virtual_array import VirtualArrayConfig
    from tilenet.geometry import ArrayGeometry

    rows, cols = args.array
    faulty = [rc for rc, _, _ in args.inject_fault]
    for rc in [*args.missing, args.usb_tile, *(rc for rc, _ in args.yaw), *faulty]:
        if not (rc[0] < rows and rc[1] < cols):
            raise UsageError(f"tile {rc[0]},{rc[1]} is outside the {rows}x{cols} array")
    if any(rc in args.missing for rc in faulty):
        raise UsageError("--inject-fault names a --missing tile")
    if args.usb_tile in args.missing:
        raise UsageError(f"--usb-tile {args.usb_tile} cannot be --missing")
    if args.object is None and args.start is not None:
        raise UsageError("--start needs --object (the object to put there)")
    geom = ArrayGeometry(rows=rows, cols=cols)
    if args.yaw:
        geom = geom.with_yaws(dict(args.yaw))
    return VirtualArrayConfig(
        array=geom,
        baud=args.baud,
        faults=FaultModel(byte_corrupt_rate=args.byte_error_rate),
        missing=frozenset(args.missing),
        root=args.usb_tile,
        seed=args.seed,
        shared_ticker=not args.own_loops,
        motor_faults=tuple(args.inject_fault),
    )


def _physics(args: argparse.Namespace, cfg: Any) -> Any:
    """The surface physics with the object placed (None without ``--object``)."""
    if args.object is None:
        return None
    from sim.physics import PhysicsError
    from sim.physics.backends import make_physics

    geom = cfg.array
    start = args.start if args.start is not None else geom.tile_centre(0, 0)
    try:
        physics = make_physics(args.physics, geom, seed=args.seed)
        physics.place_object(args.object, *start)
    except PhysicsError as exc:
        raise UsageError(
            f"--object {args.object} at --start {start[0]:g},{start[1]:g}: {exc}"
        ) from None
    return physics


def run_serve(args: argparse.Namespace) -> int:
    cfg = _array_config(args)
    physics = _physics(args, cfg)
    try:
        return asyncio.run(_serve(args, cfg, physics))
    except Exception as exc:
        os_error = first_exception(exc, (OSError,))  # inside the array's TaskGroup
        if os_error is None:
            raise
        what = f"port {args.motive_port}/{args.motive_port + 1}: " if args.object else ""
        return fail("sim serve", f"{what}{os_error}", EXIT_UNREACHABLE)


def tracker_url(command_port: int) -> str:
    """The ``natnet://`` URL of a simulated Motive on this host at ``command_port``."""
    if command_port == MOTIVE_COMMAND_PORT:
        return "natnet://127.0.0.1"
    return f"natnet://127.0.0.1:{command_port}?data_port={command_port + 1}"


async def _serve(args: argparse.Namespace, cfg: Any, physics: Any) -> int:
    from sim.pty_bridge import PtyBridge
    from sim.virtual_array import VirtualArray

    rows, cols = args.array
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    with contextlib.suppress(NotImplementedError, RuntimeError):
        # Ctrl-C and SIGTERM end the service cleanly (exit 0, tiles in safe hold).
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
    array = VirtualArray(rows, cols, cfg)
    async with contextlib.AsyncExitStack() as stack:
        await stack.enter_async_context(array)
        bridge = await stack.enter_async_context(PtyBridge(array.host))
        world = await stack.enter_async_context(_World.open(args, array, physics))
        if args.link is not None:
            _make_link(args.link, bridge.path)
            stack.callback(_remove_link, args.link)
        print(bridge.path, flush=True)
        if world is not None:
            print(tracker_url(args.motive_port), flush=True)
        extra = f"; {world.describe()}" if world is not None else ""
        print(
            f"tilenet sim serve: {rows}x{cols} virtual array (seed {args.seed}) on "
            f"{bridge.path}{extra}; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        await _wait(stop, bridge, args.duration, world)
    held = sum(d.energised for d in array.drivers.values())
    st = bridge.stats
    tail = f"; {world.summary()}" if world is not None else ""
    print(
        f"tilenet sim serve: stopped; {st.frames_from_client} frame(s) in, "
        f"{st.frames_to_client} out, {st.frames_dropped_to_client} dropped; "
        f"{held} of {len(array.drivers)} tile(s) closed energised, holding{tail}",
        file=sys.stderr,
        flush=True,
    )
    return 0


async def _wait(stop: asyncio.Event, bridge: Any, duration: float | None, world: Any) -> None:
    """Until a signal, the bridge closing, or ``duration`` s; the physics runs meanwhile."""
    async with asyncio.TaskGroup() as tg:
        waits = {tg.create_task(stop.wait()), tg.create_task(bridge.wait_closed())}
        runner = tg.create_task(world.surface.run()) if world is not None else None
        try:
            async with asyncio.timeout(duration):
                await asyncio.wait(waits, return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass
        for task in waits:
            task.cancel()
        if runner is not None:
            runner.cancel()


def _make_link(link: Path, target: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        if link.is_symlink():
            link.unlink()
    os.symlink(target, link)


def _remove_link(link: Path) -> None:
    with contextlib.suppress(OSError):
        link.unlink()


class _World:
    """The object on the served array: physics fed by the motors, streamed by a Motive."""

    def __init__(self, args: argparse.Namespace, surface: Any, motive: Any) -> None:
        self.args = args
        self.surface = surface
        self.motive = motive

    @classmethod
    @contextlib.asynccontextmanager
    async def open(cls, args: argparse.Namespace, array: Any, physics: Any) -> Any:
        if physics is None:
            yield None
            return
        from sim.motive import BodyPose, SimulatedMotive
        from sim.surface_loop import SurfaceLoop

        surface = SurfaceLoop(physics, lambda: array.poses(measured=False))
        motive = SimulatedMotive(
            lambda: [BodyPose(args.object_id, surface.true_pose())],
            version=(3, 0),
            rate_hz=120.0,
            host="127.0.0.1",
            command_port=args.motive_port,
            data_port=args.motive_port + 1,
            multicast_interface="0.0.0.0",
        )
        surface.start()
        async with motive:
            yield cls(args, surface, motive)

    def describe(self) -> str:
        x, y, _ = self.surface.true_pose()
        return (
            f"{self.args.object} (rigid body {self.args.object_id}) at ({x:.1f}, {y:.1f}) mm, "
            f"{self.args.physics} physics, simulated Motive on {tracker_url(self.args.motive_port)}"
        )

    def summary(self) -> str:
        p = self.surface.physics.object_state().position
        return (
            f"{self.args.object} last at ({float(p[0]):.1f}, {float(p[1]):.1f}) mm, "
            f"{self.motive.stats.frames_sent} NatNet frame(s) sent"
        )
