"""``tilenet sim run``: one closed-loop manipulation run in simulation.

Runs the coordinator, real tile agents on the simulated bus, the motors and the
surface physics together (:mod:`sim.closed_loop`); every argument, and the
output folder, is checked before the simulation starts.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from apps.array_args import add_array_option
from apps.cli import UsageError, add_command
from apps.exit_codes import EXIT_FAILED, EXIT_OK, epilog
from apps.logs import configure_logging
from apps.objects_args import add_object_options, several_objects
from apps.values import input_file, integer, make_output_dir, number, point
from apps.view_args import add_view_options, check_view_options, open_view

EXIT_REACHED, EXIT_NOT_REACHED = EXIT_OK, EXIT_FAILED

OBJECTS = ("cube", "puck", "sphere", "tetrahedron")

DESCRIPTION = """\
One closed-loop manipulation run in simulation: the coordinator, the tile agents
on the simulated bus, the motors and the surface physics together, moving an
object to a target or round one of the paper's cyclic tasks.

Virtual time by default (as fast as the CPU allows, deterministic for --seed);
--realtime runs on the wall clock. Progress is shown on a terminal; the outcome
(reached or not, time, path of regions) is printed (JSON with --json), and
--out DIR (default out/sim) receives trajectory.png (array outline, regions,
path, start and targets), run.json (the outcome, every leg, events and the
trajectory) and run.jsonl (the coordinator's record: every command and the pose
each tile took).

Examples:
  tilenet sim run --array 2x2 --object puck --start -130.5,130.5 --target 150.5,-110.5
  tilenet sim run --object puck --cycle tiles --cycles 3
  tilenet sim run --object sphere --cycle material --phi-meaning plate_tilt
"""


def register(sim_sub: Any) -> None:
    p = add_command(
        sim_sub,
        "run",
        help="closed-loop run: coordinator, agents, bus and physics together",
        description=DESCRIPTION,
        epilog=epilog(ok="every target reached", failed="not reached", uses=(0, 1, 130)),
        full_name="sim run",
    )
    add_array_option(p, default=(2, 2))
    add_object_options(p, kinds=OBJECTS, default="puck")  # also several: KIND@X,Y->X,Y
    p.add_argument(
        "--start",
        type=point,
        default=None,
        metavar="X,Y",
        help="start, mm array frame (default: tile (0,0)'s centre; a cycle's first waypoint)",
    )
    p.add_argument(
        "--target",
        type=point,
        action="append",
        default=[],
        metavar="X,Y",
        help="target, mm array frame (repeat for several legs in order)",
    )
    _add_task_options(p)
    _add_model_options(p)
    _add_output_options(p)
    p.set_defaults(func=run)


def _add_task_options(p: argparse.ArgumentParser) -> None:
    """``--cycle``, ``--cycles``, ``--seed``."""
    p.add_argument(
        "--cycle",
        choices=("tiles", "material"),
        default=None,
        help="the paper's cyclic tasks: tile to tile round the array, or strip to strip "
        "through the material, tiles discouraged in the plan (instead of --target)",
    )
    p.add_argument(
        "--cycles", type=integer(1, 1000), default=3, metavar="N", help="laps of --cycle (3)"
    )
    p.add_argument(
        "--seed",
        type=integer(0, 2**32 - 1),
        default=0,
        metavar="N",
        help="seed for bus, tracker, physics (0)",
    )


def _add_model_options(p: argparse.ArgumentParser) -> None:
    """The physics, the controller, time and the tracker's imperfections."""
    p.add_argument(
        "--physics",
        choices=("25d", "sheet", "mujoco"),
        default="25d",
        help="physics backend: 25d (numpy, default), sheet (the deformable sheet; fast with "
        "the [fast] extra) or mujoco (the [mujoco] extra)",
    )
    p.add_argument(
        "--phi-meaning",
        choices=("polar", "plate_tilt"),
        default=None,
        help="how the pose table's φ is read (default: the table's own, or the config's)",
    )
    p.add_argument(
        "--config", type=input_file, default=None, metavar="FILE", help="controller TOML"
    )
    p.add_argument(
        "--realtime", action="store_true", help="run on the wall clock (default virtual time)"
    )
    p.add_argument(
        "--timeout",
        type=number(0.0, 1e6, lo_open=True, unit="s", what="a time"),
        default=120.0,
        metavar="S",
        help="give up after S simulated seconds (default 120)",
    )
    p.add_argument(
        "--noise",
        type=number(0.0, 1000.0, unit="mm", what="a distance"),
        default=0.0,
        metavar="MM",
        help="tracker noise, mm (0)",
    )
    p.add_argument(
        "--latency",
        type=number(0.0, 10.0, unit="s", what="a time"),
        default=0.0,
        metavar="S",
        help="tracker latency, s (0)",
    )
    p.add_argument(
        "--pose-rate",
        type=number(0.0, lo_open=True, unit="Hz", what="a rate"),
        default=100.0,
        metavar="HZ",
        help="how often the physics reads the motors' poses (100 Hz)",
    )


def _add_output_options(p: argparse.ArgumentParser) -> None:
    """``--out``, ``--no-figure``, ``--json``, ``--log``."""
    p.add_argument(
        "--out", type=Path, default=Path("out/sim"), metavar="DIR", help="output folder (out/sim)"
    )
    p.add_argument("--no-figure", action="store_true", help="do not write trajectory.png")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.add_argument("--log", action="store_true", help="coordinator logs (warnings) to stderr")
    add_view_options(p, virtual_time=True)


def _spec(args: argparse.Namespace) -> Any:
    from sim.closed_loop import ClosedLoopError, SimRunSpec, cycle_targets
    from sim.physics import ObjectKind
    from tilenet.control import ControllerConfig, load_controller_config
    from tilenet.geometry import ArrayGeometry, ConfigError
    from tilenet.regions import RegionId, RegionPartition

    rows, cols = args.array
    if args.cycle is not None and args.target:
        raise UsageError("give either --target or --cycle, not both")
    if args.cycle is None and not args.target:
        raise UsageError("give a --target X,Y (or a --cycle)")
    try:
        config = (
            load_controller_config(args.config) if args.config is not None else ControllerConfig()
        )
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    part = RegionPartition(ArrayGeometry(rows=rows, cols=cols))
    task = "point-to-point"
    if args.cycle == "material" and config.planning.transition.inter_tile_to_tile == 1.0:
        # A material tour must not detour over the tiles: make entering one
        # from a strip cost 5× (as bench/manipulation.py does), unless the
        # config already says how much.
        transition = config.planning.transition.model_copy(update={"inter_tile_to_tile": 5.0})
        planning = config.planning.model_copy(update={"transition": transition})
        config = config.model_copy(update={"planning": planning})
    if args.cycle is not None:
        try:
            targets = cycle_targets(part, args.cycle, args.cycles)
        except ClosedLoopError as exc:
            raise UsageError(str(exc)) from None
        start = args.start or targets[-1]
        task = f"cycle {args.cycle} ×{args.cycles}"
    else:
        targets = list(args.target)
        start = args.start or part.region(RegionId.tile(0, 0)).centre
    spec = SimRunSpec(
        rows=rows,
        cols=cols,
        object=ObjectKind(args.object),
        start=start,
        targets=tuple(targets),
        seed=args.seed,
        physics=args.physics,
        phi_meaning=args.phi_meaning,
        controller=config,
        timeout_s=args.timeout,
        pose_rate_hz=args.pose_rate,
        noise_mm=args.noise,
        latency_s=args.latency,
        realtime=args.realtime,
        task=task,
    )
    try:
        spec.validate()
    except ClosedLoopError as exc:
        raise UsageError(str(exc)) from None
    return spec


def _watcher(args: argparse.Namespace, spec: Any) -> tuple[Any, Any]:
    """(the live view, the simulator's feed to it), or (None, None) without viewer options."""
    view = open_view(args, title=f"{spec.object.value} on {spec.rows}x{spec.cols}, {spec.task}")
    if view is None:
        return None, None
    from sim.viewer_feed import SimViewFeed

    return view, SimViewFeed(view.scene, pacer=None if spec.realtime else view.pacer)


def run(args: argparse.Namespace) -> int:
    if several_objects(args):
        from apps.several_cmd import run_sim

        return run_sim(args)
    spec = _spec(args)
    check_view_options(args)
    if spec.realtime and getattr(args, "speed", None) is not None:
        raise UsageError("--speed paces virtual time: drop --realtime")
    make_output_dir(args.out, "--out")  # before the simulation, not after it
    configure_logging(level=logging.WARNING if args.log else logging.CRITICAL)
    from sim.closed_loop import Progress, simulate

    view, watcher = _watcher(args, spec)

    show = sys.stdout.isatty() and not args.json
    progress_cb = None
    live: Any = None
    if show:
        from rich.console import Console
        from rich.live import Live
        from rich.text import Text

        console = Console()
        live = Live(Text("starting…"), console=console, refresh_per_second=4, transient=True)
        last = [-1.0]

        async def progress_cb(pr: Progress) -> None:
            # Redraw at most ~5 times per simulated second: cheap in virtual time.
            if pr.time_s - last[0] < 0.2:
                return
            last[0] = pr.time_s
            xy = (
                "—" if pr.object_xy is None else f"({pr.object_xy[0]:7.1f}, {pr.object_xy[1]:7.1f})"
            )
            live.update(
                Text(
                    f"t = {pr.time_s:6.1f} s  leg {pr.leg + 1}/{pr.legs}  {pr.phase:<12} "
                    f"in {pr.region or '—'} → {pr.next_region or '—'}  object {xy} mm"
                )
            )

    if live is not None:
        with live:
            result = simulate(spec, on_progress=progress_cb, watcher=watcher)
    else:
        result = simulate(spec, watcher=watcher)
    if watcher is not None:
        watcher.close()
    record = result.to_dict()
    figure = None
    if not args.no_figure:
        figure = _figure(spec, result, args.out / "trajectory.png")
        if figure is not None:
            record["figure"] = str(figure)
    (args.out / "run.json").write_text(json.dumps(record, indent=1))
    (args.out / "run.jsonl").write_text(result.record)
    if args.json:
        brief = {k: v for k, v in record.items() if k not in ("trajectory", "events")}
        print(json.dumps(brief))
    else:
        _print_outcome(result, args.out, figure)
    if view is not None:
        view.finish("tilenet sim run")
    return EXIT_REACHED if result.reached else EXIT_NOT_REACHED


def _figure(spec: Any, result: Any, path: Path) -> Path | None:
    from apps.sim_run_figure import FigureUnavailable, Track, plot_trajectories
    from tilenet.regions import RegionPartition

    part = RegionPartition(spec.geometry())
    state = "reached" if result.reached else "NOT reached"
    title = (
        f"{spec.object.value}, {spec.task}, {spec.rows}x{spec.cols}, "
        f"phi {spec.to_dict()['phi_meaning']}: {state} in {result.time_s:.1f} s"
    )
    track = Track(result.trajectory[:, 1:3], spec.start, list(spec.targets), result.reached)
    try:
        return plot_trajectories(part, [track], path, title=title)
    except FigureUnavailable as exc:
        print(f"tilenet sim run: no figure: {exc}", file=sys.stderr)
        return None


def _print_outcome(result: Any, out: Path, figure: Path | None) -> None:
    spec = result.spec
    verdict = "reached" if result.reached else "NOT reached"
    done = sum(leg.reached for leg in result.legs)
    print(
        f"{spec.object.value} on {spec.rows}x{spec.cols}: {verdict} "
        f"({done}/{len(spec.targets)} target(s)) in {result.time_s:.2f} s simulated, "
        f"{result.wall_s:.1f} s wall"
    )
    for i, leg in enumerate(result.legs, 1):
        mark = "ok " if leg.reached else "FAIL"
        print(
            f"  {mark} leg {i}: ({leg.target[0]:.1f}, {leg.target[1]:.1f}) mm "
            f"in {leg.time_s:.2f} s — {leg.reason}"
        )
    print("  path: " + " → ".join(result.path))
    x, y, _ = result.final_position
    print(
        f"  final position ({x:.1f}, {y:.1f}) mm; {result.poses_taken} pose(s) taken, "
        f"{result.saturated} saturated"
    )
    print(f"  wrote {out / 'run.json'}" + (f" and {figure}" if figure else ""))
