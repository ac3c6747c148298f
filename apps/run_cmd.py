"""``tilenet run``: move an object to a target on a real (or virtual) tile array.

Every argument is checked before the port is opened (:func:`_prepare`). Then the
array is enumerated and discovered once; its shape is what answered, and a
given ``--array`` (size or geometry file) that disagrees is refused
(:func:`apps.array_args.check_shape`). The controller is built for that shape
and the coordinator (or the dry run) set up without enumerating again.

Ctrl-C and SIGTERM cancel the run (:func:`apps.runner.run_async`): the
coordinator leaves every tile in safe hold on the way out, and the one line
printed says how many acknowledged.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apps.array_args import (
    add_tile_option,
    answered_shape,
    check_shape,
    fail,
    grid_size,
    refusal_line,
    retry_for,
)
from apps.cli import UsageError, add_command, first_exception
from apps.exit_codes import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_UNREACHABLE,
    EXIT_USAGE,
    epilog,
)
from apps.logs import configure_logging
from apps.objects_args import add_object_options, several_objects
from apps.runner import note_on_interrupt, run_async
from apps.values import input_file, integer, number, output_file, point
from apps.view_args import LiveView, add_view_options, open_view
from firmware_proto.link import BadLinkURL, LinkError, open_link
from firmware_proto.session import HostSession, Nacked, SessionError
from tilenet.aliases import NEUTRAL_POSE
from tilenet.control import Controller, ControllerConfig, TargetError, load_controller_config
from tilenet.coordinator import Coordinator, DryRunReport, RunOutcome, dry_run, open_recorder
from tilenet.coordinator.events import Event, EventKind, EventSink
from tilenet.geometry import ArrayGeometry, ConfigError, load_array_geometry
from tilenet.host import ArrayClient
from tilenet.regions import RegionPartition
from tilenet.tracking import ObjectTracker, TrackingError, load_transform, tracker_from_url

DESCRIPTION = """\
Move an object to a target on a tile array.

Connects to the array on --port (a serial device such as /dev/ttyACM0, a
pseudo-terminal from tilenet sim serve, or a link URL such as sim://2x2),
tracks the object with --tracker (natnet://HOST for OptiTrack Motive,
replay:FILE for a recording), and runs until the object is within 15 mm of
--target for 1 s, leaves the array, cannot be routed, or --max-time passes.
Every tile is left in safe hold on exit, also on Ctrl-C and SIGTERM; the tiles'
watchdog then latches them (tilenet array --port P resume --all clears it).

The array's size is what answers enumeration; --array RxC (or a geometry TOML
file) is checked against it. --calibration reads the mocap-to-array transform
written by tilenet calibrate.

--dry-run enumerates and discovers the array, finds the start (from the
tracker, or --start), plans the route and validates every move against the
workspace and the material constraint, without moving anything or arming the
tiles' watchdog.

Logs go to stderr (JSON lines with --log-json); the outcome to stdout (JSON
with --json). Negative coordinates need no '=': --start -130.5,130.5.

Examples:
  tilenet run --port /dev/ttyACM0 --tracker natnet://192.0.2.10 --object-id 1 \\
      --target 150.5,-110.5
  tilenet run --port sim://2x2 --start -130.5,130.5 --target 130.5,130.5 --dry-run
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "run",
        help="move an object to a target on a tile array (or --dry-run to plan and validate)",
        description=DESCRIPTION,
        epilog=epilog(
            ok="the target reached (dry run: the plan is valid)",
            failed="not reached (dry run: problems found, listed)",
        ),
    )
    p.add_argument(
        "--port", required=True, metavar="URL", help="array link: /dev/ttyACM0, a pty, sim://2x2"
    )
    p.add_argument("--tracker", metavar="URL", help="natnet://HOST[:PORT] or replay:FILE")
    p.add_argument(
        "--object-id",
        type=integer(0, 2**31 - 1),
        default=1,
        metavar="N",
        help="rigid-body id of the object (1)",
    )
    p.add_argument("--target", type=point, metavar="X,Y", help="target, mm, array frame")
    add_object_options(p)  # several objects: --object KIND#ID@X,Y->X,Y, --tasks FILE
    p.add_argument(
        "--start", type=point, metavar="X,Y", help="start, mm, for a dry run without a tracker"
    )
    p.add_argument(
        "--array",
        default=None,
        metavar="RxC|FILE",
        help="the size you expect (checked against what answers), or an array geometry TOML",
    )
    add_tile_option(p, "--root", default=None, help="the tile on the USB cable (0,0)")
    p.add_argument(
        "--root-yaw", type=int, default=0, choices=range(4), help="its quarter turns, 0..3"
    )
    p.add_argument(
        "--config", type=input_file, metavar="FILE", help="controller configuration TOML file"
    )
    p.add_argument(
        "--calibration",
        type=input_file,
        metavar="FILE",
        help="mocap → array transform, the JSON written by tilenet calibrate",
    )
    p.add_argument(
        "--max-time",
        type=number(0.0, 1e6, lo_open=True, unit="s", what="a time"),
        default=None,
        metavar="S",
        help="give up after S seconds",
    )
    p.add_argument(
        "--record",
        type=output_file,
        metavar="FILE",
        help="record the run: JSON lines, or MCAP for *.mcap",
    )
    p.add_argument("--dry-run", action="store_true", help="plan and validate; move nothing")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.add_argument("--log-json", action="store_true", help="structured logs as JSON lines")
    p.add_argument("--quiet", action="store_true", help="log warnings and errors only")
    add_view_options(p, virtual_time=False)
    p.set_defaults(func=run)


@dataclass
class _Plan:
    """What the arguments asked for, checked: all but the array's shape."""

    expected: tuple[int, int] | None
    geometry_file: ArrayGeometry | None
    config: ControllerConfig
    tracker: ObjectTracker | None


def parse_array(text: str) -> tuple[tuple[int, int] | None, ArrayGeometry | None]:
    """``--array``: (a size, None) for ``ROWSxCOLS``, (its size, the geometry) for a TOML file."""
    try:
        return grid_size(text), None
    except argparse.ArgumentTypeError as exc:
        path = Path(text)
        if "x" in text.lower() and not path.suffix:
            raise UsageError(f"--array: {exc}") from None
        if not path.is_file():
            raise UsageError(
                f"--array must be ROWSxCOLS or an existing TOML file, got {text!r}"
            ) from None
    geometry = load_array_geometry(path)
    return (geometry.rows, geometry.cols), geometry


def _prepare(args: argparse.Namespace) -> _Plan:
    """Check every argument (a UsageError, one line) before any port is opened."""
    try:
        expected, geometry = parse_array(args.array) if args.array else (None, None)
        config = load_controller_config(args.config) if args.config else ControllerConfig()
        transform = load_transform(args.calibration) if args.calibration else None
        tracker: ObjectTracker | None = None
        if args.tracker:
            _check_replay(args.tracker)
            tracker = tracker_from_url(
                args.tracker, object_id=args.object_id, array_from_mocap=transform
            )
    except (ConfigError, TrackingError) as exc:
        raise UsageError(str(exc)) from None
    if tracker is None and not (args.dry_run and args.start is not None):
        raise UsageError("--tracker is required (a dry run may give --start instead)")
    if expected is not None:
        if args.root is not None and not (
            args.root[0] < expected[0] and args.root[1] < expected[1]
        ):
            raise UsageError(f"--root {args.root} is outside the {expected[0]}x{expected[1]} array")
        _controller(ArrayGeometry(rows=expected[0], cols=expected[1]), args, config)
    mcap = args.record is not None and args.record.suffix == ".mcap" and not args.dry_run
    if mcap and importlib.util.find_spec("mcap") is None:
        raise UsageError(
            "--record *.mcap needs the mcap extra: .venv/bin/pip install -e '.[mcap]' "
            "(or record JSON lines: --record run.jsonl)"
        )
    return _Plan(expected, geometry, config, tracker)


def _check_replay(url: str) -> None:
    if url.startswith("replay:"):
        path = Path(url.removeprefix("replay:").split("?", 1)[0])
        if not path.is_file():
            raise UsageError(f"--tracker {url}: no such recording {str(path)!r}")


def _controller(
    geometry: ArrayGeometry, args: argparse.Namespace, config: ControllerConfig
) -> Controller:
    try:
        return Controller(RegionPartition(geometry), args.target, config)
    except TargetError as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    if several_objects(args):
        from apps.several_cmd import run_real

        return run_real(args, parse_array)
    if args.target is None:
        raise UsageError("give --target X,Y (or --object/--tasks for several objects)")
    plan = _prepare(args)
    configure_logging(
        json_logs=args.log_json, level=logging.WARNING if args.quiet else logging.INFO
    )
    if args.dry_run:
        note_on_interrupt("dry run: nothing was moved")
    try:
        # Real time even for sim:// (the tracker, a recording or Motive, runs on the wall clock).
        view = None if args.dry_run else open_view(args, title=f"tilenet run on {args.port}")
        return run_async(lambda: _main(args, plan, view))
    except Exception as exc:
        return _failure(args, plan, exc)


def _failure(args: argparse.Namespace, plan: _Plan, exc: Exception) -> int:
    """One line for the failures reaching the array or the tracker; anything else re-raised."""
    if first_exception(exc, BrokenPipeError) is not None:
        raise exc  # stdout closed (piped into head): apps.cli.main exits quietly
    nacked = first_exception(exc, Nacked)
    if nacked is not None:
        return fail("run", refusal_line(nacked, args.port), EXIT_REFUSED)
    known = first_exception(exc, _UNREACHABLE)
    if known is None:
        raise exc
    if isinstance(known, BadLinkURL):
        return fail("run", f"--port {args.port}: {known}", EXIT_USAGE)
    if isinstance(known, LinkError):
        return fail("run", f"cannot open {args.port}: {known}", EXIT_UNREACHABLE)
    if isinstance(known, TimeoutError):
        wait = plan.config.runtime.first_sample_s
        return fail(
            "run",
            f"no sample of rigid body {args.object_id} from {args.tracker} within {wait:g} s: "
            "is Motive streaming to this host, and is the rigid-body id right?",
            EXIT_UNREACHABLE,
        )
    return fail("run", str(known) or type(known).__name__, EXIT_UNREACHABLE)


#: Failures reaching the array or the tracker (reported in one line, exit 3).
_UNREACHABLE = (LinkError, SessionError, TrackingError, TimeoutError, OSError)


async def _main(args: argparse.Namespace, plan: _Plan, view: LiveView | None = None) -> int:
    link = await open_link(args.port)
    try:
        # HostSession starts its seqs at random: the tiles' duplicate filter remembers
        # (HOST, seq) pairs for 2 s, and another program (tilenet discover) may have
        # used the low ones just before.
        async with HostSession(link, retry=retry_for(args.port)) as session:
            client = ArrayClient(
                session, root=args.root or (0, 0), root_yaw=args.root_yaw, grid=plan.expected
            )
            geometry = await _learn_shape(client, args, plan)
            controller = _controller(geometry, args, plan.config)
            return await _with_client(args, client, geometry, controller, plan.tracker, view)
    finally:
        await link.close()


async def _learn_shape(client: ArrayClient, args: argparse.Namespace, plan: _Plan) -> ArrayGeometry:
    """Enumerate and discover; the geometry of the shape that answered (or the file's)."""
    await client.enumerate(settle_s=plan.config.runtime.enumerate_settle_s)
    topo = await client.discover()
    check_shape(topo, plan.expected, root=args.root, exact=True)
    rows, cols = answered_shape(topo)
    client.grid = (rows, cols)
    if plan.geometry_file is not None:
        return plan.geometry_file
    return ArrayGeometry(rows=rows, cols=cols)


class _SafeHoldNote:
    """Turns the coordinator's ``safe_hold`` event into the line an interruption prints."""

    def __call__(self, event: Event) -> None:
        if event.kind is EventKind.SAFE_HOLD:
            tiles, of = event.fields["tiles"], event.fields["of"]
            note_on_interrupt(f"{tiles} of {of} tiles left in safe hold")


async def _with_client(
    args: argparse.Namespace,
    client: ArrayClient,
    geometry: ArrayGeometry,
    controller: Controller,
    tracker: ObjectTracker | None,
    view: LiveView | None = None,
) -> int:
    if args.dry_run:
        if args.start is not None or tracker is None:
            report = await dry_run(
                client, controller, geometry, start=args.start, enumerate_array=False
            )
        else:
            async with tracker:
                report = await dry_run(
                    client, controller, geometry, tracker=tracker, enumerate_array=False
                )
        _print_dry_run(report, as_json=args.json)
        return EXIT_OK if report.ok else EXIT_FAILED
    assert tracker is not None
    header = {"rows": geometry.rows, "cols": geometry.cols, "target": list(controller.target)}
    recorder = open_recorder(args.record, header=header) if args.record else None
    events = EventSink()
    events.subscribe(_SafeHoldNote())
    tap = None
    try:
        async with tracker:
            coordinator = Coordinator(
                client, tracker, controller, geometry, recorder=recorder, events=events
            )
            if view is not None:
                now = asyncio.get_running_loop().time()
                tap = view.attach_array_run(
                    coordinator.events, recorder, client.session, geometry, controller.target, now
                )
            await coordinator.setup(enumerate_array=False)
            outcome = await coordinator.run(max_time_s=args.max_time)
    finally:
        if tap is not None:
            tap.close()
        if recorder is not None:
            recorder.close()
    _print_outcome(outcome, as_json=args.json)
    if view is not None:
        view.finish("tilenet run")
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
    print("every tile left in safe hold; tilenet array --port PORT resume --all clears the latch")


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
