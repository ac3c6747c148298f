"""``tilenet run``: move an object to a target on a real (or virtual) tile array.

Connects to the array on ``--port`` (a serial device such as /dev/ttyACM0, a
pseudo-terminal, or any link URL such as ``sim://2x2``), tracks the object
with ``--tracker`` (``natnet://HOST`` for OptiTrack, ``replay:FILE`` for a
recording), and runs the coordinator until the object is within 15 mm of
``--target`` for 1 s, leaves the array, cannot be routed, or ``--max-time``
passes. Every tile is left in safe hold on exit (also on Ctrl-C).

``--dry-run`` enumerates and discovers the array, finds the start (from the
tracker, or ``--start``), plans the route and validates every move against the
workspace and the material constraint — without moving anything or arming the
tiles' watchdog.

Logs (structlog) go to stderr, JSON lines with ``--log-json``; the outcome goes
to stdout (JSON with ``--json``). Exit status: 0 reached / dry run valid;
1 not reached / dry run found problems; 2 bad arguments or configuration;
3 the array or the tracker could not be reached.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import re
import signal
import sys
from pathlib import Path
from typing import Any

from apps.array_args import coord, grid_size
from apps.cli import UsageError, add_command
from apps.logs import configure_logging
from apps.objects_args import add_object_options, several_objects
from firmware_proto.link import LinkError, open_link
from firmware_proto.session import HostSession, SessionError
from tilenet.aliases import NEUTRAL_POSE
from tilenet.control import Controller, ControllerConfig, TargetError, load_controller_config
from tilenet.coordinator import Coordinator, DryRunReport, RunOutcome, dry_run, open_recorder
from tilenet.geometry import ArrayGeometry, ConfigError, load_array_geometry
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.regions import RegionPartition
from tilenet.tracking import ObjectTracker, TrackingError, load_transform, tracker_from_url

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_UNREACHABLE = 0, 1, 2, 3

_SIZE = re.compile(r"^\d+[xX]\d+$")


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "run",
        help="move an object to a target on a tile array (or --dry-run to plan and validate)",
        doc=__doc__,
    )
    p.add_argument("--port", required=True, help="array link: /dev/ttyACM0, a pty, sim://2x2")
    p.add_argument("--tracker", help="natnet://HOST[:PORT] or replay:FILE")
    p.add_argument("--object-id", type=int, default=1, help="rigid-body id of the object")
    p.add_argument("--target", help="X,Y target in mm, array frame (negative: --target=-150,20)")
    add_object_options(p)  # several objects: --object KIND#ID@X,Y->X,Y, --tasks FILE
    p.add_argument(
        "--start", help="X,Y start in mm for a dry run without a tracker (--start=-130,130)"
    )
    p.add_argument("--array", default="2x2", help="ROWSxCOLS or an array geometry TOML file")
    p.add_argument(
        "--root", type=coord, default=(0, 0), help="ROW,COL of the tile on the USB cable"
    )
    p.add_argument("--root-yaw", type=int, default=0, choices=range(4), help="its quarter turns")
    p.add_argument("--config", type=Path, help="controller configuration TOML file")
    p.add_argument("--calibration", type=Path, help="mocap → array transform (tilenet calibrate)")
    p.add_argument("--max-time", type=float, default=None, help="give up after S seconds")
    p.add_argument("--record", type=Path, help="record the run: JSON lines, or MCAP for *.mcap")
    p.add_argument("--dry-run", action="store_true", help="plan and validate; move nothing")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.add_argument("--log-json", action="store_true", help="structured logs as JSON lines")
    p.add_argument("--quiet", action="store_true", help="log warnings and errors only")
    p.set_defaults(func=run)


def parse_pair(text: str, what: str) -> tuple[float, float]:
    """``"X,Y"`` → (x, y) floats; a UsageError naming ``what`` otherwise."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return (float(parts[0]), float(parts[1]))
    except ValueError:
        raise UsageError(f"{what} must be two numbers A,B, got {text!r}") from None


def parse_array(text: str) -> ArrayGeometry:
    """``ROWSxCOLS`` (default geometry) or a TOML file."""
    if _SIZE.match(text.strip()):
        try:
            rows, cols = grid_size(text)
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"--array: {exc}") from None
        return ArrayGeometry(rows=rows, cols=cols)
    path = Path(text)
    if not path.exists():
        raise UsageError(f"--array must be ROWSxCOLS or an existing TOML file, got {text!r}")
    return load_array_geometry(path)


def run(args: argparse.Namespace) -> int:
    if several_objects(args):
        from apps.several_cmd import run_real

        return run_real(args, parse_array)
    if args.target is None:
        raise UsageError("give --target X,Y (or --object/--tasks for several objects)")
    configure_logging(
        json_logs=args.log_json, level=logging.WARNING if args.quiet else logging.INFO
    )
    try:
        geometry = parse_array(args.array)
        config = load_controller_config(args.config) if args.config else ControllerConfig()
        target = parse_pair(args.target, "--target")
        start = parse_pair(args.start, "--start") if args.start else None
        controller = Controller(RegionPartition(geometry), target, config)
        transform = load_transform(args.calibration) if args.calibration else None
        tracker: ObjectTracker | None = None
        if args.tracker:
            tracker = tracker_from_url(
                args.tracker, object_id=args.object_id, array_from_mocap=transform
            )
    except (ConfigError, TargetError, TrackingError) as exc:
        raise UsageError(str(exc)) from None
    if tracker is None and not (args.dry_run and start is not None):
        raise UsageError("--tracker is required (a dry run may give --start instead)")
    try:
        return asyncio.run(_main(args, geometry, controller, tracker, start))
    except asyncio.CancelledError:
        print("tilenet run: stopped (SIGTERM); tiles left in safe hold", file=sys.stderr)
        return 143
    except Exception as exc:
        known = [e for e in _leaves(exc) if isinstance(e, _UNREACHABLE)]
        if not known:
            raise
        print(f"tilenet run: error: {known[0]}", file=sys.stderr)
        return EXIT_UNREACHABLE


#: Failures reaching the array or the tracker (reported in one line, exit 3).
_UNREACHABLE = (LinkError, SessionError, TrackingError, TimeoutError, OSError)


def _leaves(exc: BaseException) -> list[BaseException]:
    """The exceptions inside (nested) exception groups, or ``exc`` itself."""
    if not isinstance(exc, BaseExceptionGroup):
        return [exc]
    out: list[BaseException] = []
    for inner in exc.exceptions:
        out.extend(_leaves(inner))
    return out


async def _main(
    args: argparse.Namespace,
    geometry: ArrayGeometry,
    controller: Controller,
    tracker: ObjectTracker | None,
    start: tuple[float, float] | None,
) -> int:
    grid = (geometry.rows, geometry.cols)
    loop = asyncio.get_running_loop()
    me = asyncio.current_task()
    if me is not None:
        # SIGTERM (a service manager, `kill`) ends the run as Ctrl-C does: cancelled,
        # so every tile is put in safe hold on the way out.
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signal.SIGTERM, me.cancel)
    link = await open_link(args.port)
    try:
        # HostSession starts its seqs at random: the tiles' duplicate filter remembers
        # (HOST, seq) pairs for 2 s, and another program (tilenet discover) may have
        # used the low ones just before.
        async with HostSession(link, retry=DEFAULT_RETRY) as session:
            client = ArrayClient(session, root=args.root, root_yaw=args.root_yaw, grid=grid)
            return await _with_client(args, client, geometry, controller, tracker, start)
    finally:
        await link.close()


async def _with_client(
    args: argparse.Namespace,
    client: ArrayClient,
    geometry: ArrayGeometry,
    controller: Controller,
    tracker: ObjectTracker | None,
    start: tuple[float, float] | None,
) -> int:
    if args.dry_run:
        if start is not None or tracker is None:
            report = await dry_run(client, controller, geometry, start=start)
        else:
            async with tracker:
                report = await dry_run(client, controller, geometry, tracker=tracker)
        _print_dry_run(report, as_json=args.json)
        return EXIT_OK if report.ok else EXIT_FAILED
    assert tracker is not None
    header = {"rows": geometry.rows, "cols": geometry.cols, "target": list(controller.target)}
    recorder = open_recorder(args.record, header=header) if args.record else None
    try:
        async with tracker:
            coordinator = Coordinator(client, tracker, controller, geometry, recorder=recorder)
            outcome = await coordinator.run(max_time_s=args.max_time)
    finally:
        if recorder is not None:
            recorder.close()
    _print_outcome(outcome, as_json=args.json)
    return EXIT_OK if outcome.reached else EXIT_FAILED


def _print_outcome(outcome: RunOutcome, *, as_json: bool) -> None:
    if as_json:
        print(json.dumps(outcome.to_dict(), indent=2))
        return
    verdict = "reached" if outcome.reached else "NOT reached"
    print(f"{verdict}: {outcome.reason} ({outcome.time_s:.1f} s, {outcome.ticks} ticks)")
    print("path: " + " → ".join(str(r) for r in outcome.path))
    if outcome.dead_tiles:
        print(f"dead tiles: {list(outcome.dead_tiles)}")


def _fmt_pose(p: tuple[float, float, float]) -> str:
    return f"(δ {p[0]:.3f} rad, φ {p[1]:.3f} rad, r {p[2]:.1f} mm)"


def _print_dry_run(report: DryRunReport, *, as_json: bool) -> None:
    if as_json:
        print(json.dumps(report.to_dict(), indent=2))
        return
    topo = report.topology
    plan = report.plan
    print(
        f"array: {topo['grid'][0]}×{topo['grid'][1]}, {len(topo['tiles'])} tiles answered, "
        f"root {tuple(topo['root'])}, strain margin {report.strain_margin:.2f}"
    )
    print(
        f"start ({plan.start[0]:.1f}, {plan.start[1]:.1f}) mm [{report.start_source}] in "
        f"{plan.start_region}; target ({plan.target[0]:.1f}, {plan.target[1]:.1f}) mm in "
        f"{plan.target_region}"
    )
    if plan.plan is not None:
        print(f"path ({plan.plan.cost:.1f} mm): " + " → ".join(str(r) for r in plan.plan.path))
    for t in plan.transitions:
        print(f"  {t.current} → {t.next}: material {t.action}")
        for tile, pose in sorted(t.requested.items()):
            taken = t.predicted.get(tile, NEUTRAL_POSE)
            extra = "" if taken == pose else f" → takes {_fmt_pose(taken)}"
            print(f"    tile {tile}: {_fmt_pose(pose)}{extra}")
    for note in plan.notes:
        print(f"note: {note}")
    for problem in (*report.problems, *plan.problems):
        print(f"problem: {problem}")
    print("dry run OK: nothing was moved" if report.ok else "dry run found problems")
