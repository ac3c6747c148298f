"""Several objects at once: the several-object runs of ``tilenet sim run`` and ``tilenet run``.

Both are reached from their command when ``--object KIND[#ID][@X,Y]->X,Y``
(repeated) or ``--tasks FILE.toml`` is given (:mod:`apps.objects_args`):

* :func:`run_sim` — a closed-loop simulation with every object
  (:mod:`sim.multi_loop`): writes ``run.json`` (outcome per object, the
  coordination figures and the checks read from the record), ``run.jsonl`` (the
  record: every object's events tagged ``"object": id``, the ``serving`` stream,
  the true positions) and ``trajectories.png`` into ``--out``;
* :func:`run_real` — the fleet coordinator on a real (or ``sim://``) array with
  one tracker per rigid body (``--tracker``; each object's ``#ID`` is its
  rigid-body id), until every object has ended or ``--max-time``;
  ``--dry-run`` prints the cooperative plan from the given starts and moves
  nothing.

Exit status as the one-object commands: 0 every object reached its target,
1 not, 2 bad arguments, 3 (``run``) the array or tracker unreachable.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from apps.cli import UsageError, first_exception
from apps.logs import configure_logging
from apps.objects_args import fleet_task

__all__ = ["run_real", "run_sim"]

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_UNREACHABLE = 0, 1, 3


def _refuse_single_options(args: argparse.Namespace, names: tuple[str, ...]) -> None:
    for name in names:
        if getattr(args, name, None) not in (None, [], False):
            flag = "--" + name.replace("_", "-")
            raise UsageError(
                f"{flag} is for one object: with several, give each start and target in "
                "--object KIND[#ID]@X,Y->X,Y or the task file"
            )


# ---------------------------------------------------------------------- simulation


def _sim_spec(args: argparse.Namespace) -> Any:
    from sim.multi_loop import MultiRunSpec
    from sim.surface_loop import ClosedLoopError
    from tilenet.control import ControllerConfig, load_controller_config
    from tilenet.geometry import ConfigError

    _refuse_single_options(args, ("start", "target", "cycle"))
    if not args.timeout > 0:
        raise UsageError(f"--timeout must be > 0 s, got {args.timeout}")
    if args.noise < 0 or args.latency < 0:
        raise UsageError("--noise and --latency must be >= 0")
    try:
        config = (
            load_controller_config(args.config) if args.config is not None else ControllerConfig()
        )
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    rows, cols = args.array
    spec = MultiRunSpec(
        task=fleet_task(args),
        rows=rows,
        cols=cols,
        seed=args.seed,
        physics=args.physics,
        controller=config,
        phi_meaning=args.phi_meaning,
        timeout_s=args.timeout,
        pose_rate_hz=args.pose_rate,
        noise_mm=args.noise,
        latency_s=args.latency,
        label="command line",
    )
    try:
        spec.validate()
    except ClosedLoopError as exc:
        raise UsageError(str(exc)) from None
    return spec


def run_sim(args: argparse.Namespace) -> int:
    """``tilenet sim run`` with several objects."""
    spec = _sim_spec(args)
    configure_logging(level=logging.WARNING if args.log else logging.CRITICAL)
    from sim.multi_loop import run_multi, simulate_multi

    result = asyncio.run(run_multi(spec)) if args.realtime else simulate_multi(spec)
    args.out.mkdir(parents=True, exist_ok=True)
    record = result.to_dict()
    (args.out / "run.jsonl").write_text(result.record)
    figure = None if args.no_figure else _sim_figure(spec, result, args.out / "trajectories.png")
    if figure is not None:
        record["figure"] = str(figure)
    (args.out / "run.json").write_text(json.dumps(record, indent=1))
    if args.json:
        print(json.dumps(record))
    else:
        _print_sim(result, args.out, figure)
    return EXIT_REACHED if result.outcome.all_reached else EXIT_NOT_REACHED


def _sim_figure(spec: Any, result: Any, path: Path) -> Path | None:
    import numpy as np

    from apps.sim_run_figure import FigureUnavailable, Track, plot_trajectories
    from sim.multi_checks import trajectories
    from tilenet.regions import RegionPartition

    txy = trajectories(json.loads(line) for line in result.record.splitlines())
    reached = {o.object_id: o.reached for o in result.outcome.objects}
    tracks = [
        Track(
            np.asarray(txy.get(o.id, []), dtype=np.float64).reshape(-1, 3)[:, 1:],
            o.start if o.start is not None else (float("nan"), float("nan")),
            [o.target],
            reached.get(o.id, False),
        )
        for o in spec.task.objects
    ]
    title = (
        f"{len(tracks)} objects, {spec.task.mode}, {spec.rows}x{spec.cols}: "
        f"{result.outcome.reached} reached, makespan "
        f"{'—' if result.outcome.makespan_s is None else f'{result.outcome.makespan_s:.1f} s'}"
    )
    try:
        return plot_trajectories(RegionPartition(spec.geometry()), tracks, path, title=title)
    except FigureUnavailable as exc:
        print(f"tilenet sim run: no figure: {exc}", file=sys.stderr)
        return None


def _print_sim(result: Any, out: Path, figure: Path | None) -> None:
    spec, outcome, checks = result.spec, result.outcome, result.checks
    makespan = "—" if outcome.makespan_s is None else f"{outcome.makespan_s:.2f} s"
    print(
        f"{len(outcome.objects)} objects on {spec.rows}x{spec.cols} ({spec.task.mode}): "
        f"{outcome.reached} reached, makespan {makespan} simulated, {result.wall_s:.1f} s wall"
    )
    _print_objects(outcome)
    gap = "—" if checks.min_gap_mm is None else f"{checks.min_gap_mm:.1f} mm"
    print(
        f"  tiles serving two objects at once: {checks.served_overlaps}; object contacts: "
        f"{checks.contacts}; closest gap between objects: {gap}"
    )
    print(
        f"  plans {outcome.plans}, conflicts resolved {outcome.conflicts_resolved} in plans, "
        f"{outcome.waits_resolved} waits, {outcome.deadlocks} deadlocks"
    )
    print(f"  wrote {out / 'run.json'}" + (f" and {figure}" if figure else ""))


def _print_objects(outcome: Any) -> None:
    for o in outcome.objects:
        mark = "ok " if o.reached else "FAIL"
        when = "" if o.finished_s is None else f" at {o.finished_s:.2f} s"
        print(
            f"  {mark} object {o.object_id} ({o.kind}){when}: {o.reason}"
            f"{f'; waited {o.waited_s:.1f} s' if o.waits else ''}"
        )


# ---------------------------------------------------------------------- a real array


def run_real(args: argparse.Namespace, parse_array: Callable[[str], Any]) -> int:
    """``tilenet run`` with several objects (``parse_array``: ``--array`` → geometry)."""
    from tilenet.control import ControllerConfig, load_controller_config
    from tilenet.geometry import ArrayGeometry, ConfigError
    from tilenet.regions import RegionPartition
    from tilenet.tracking import TrackingError, load_transform

    configure_logging(
        json_logs=args.log_json, level=logging.WARNING if args.quiet else logging.INFO
    )
    _refuse_single_options(args, ("target", "start"))
    try:
        expected, geometry = parse_array(_array_text(args))
        if geometry is None:
            geometry = ArrayGeometry(rows=expected[0], cols=expected[1])
        config = load_controller_config(args.config) if args.config else ControllerConfig()
        transform = load_transform(args.calibration) if args.calibration else None
    except (ConfigError, TrackingError) as exc:
        raise UsageError(str(exc)) from None
    task = fleet_task(args)
    try:
        task.check(RegionPartition(geometry), need_start=args.dry_run)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.dry_run:
        return _dry_run(task, geometry, config, as_json=args.json)
    if not args.tracker:
        raise UsageError("--tracker is required (a dry run may do without)")
    try:
        return asyncio.run(_run_fleet(args, task, geometry, config, transform))
    except asyncio.CancelledError:
        print("tilenet run: stopped (SIGTERM); tiles left in safe hold", file=sys.stderr)
        return 143
    except Exception as exc:
        known = first_exception(exc, _unreachable())
        if known is None:
            raise
        print(f"tilenet run: error: {known}", file=sys.stderr)
        return EXIT_UNREACHABLE


def _array_text(args: argparse.Namespace) -> str:
    """``--array``, or the size a ``sim://RxC`` port names: planning several objects needs
    the array before it is contacted."""
    if args.array is not None:
        return str(args.array)
    match = re.match(r"^sim://(\d+x\d+)", str(args.port))
    if match is None:
        raise UsageError("give --array ROWSxCOLS (or a geometry file) with several objects")
    return match.group(1)


def _unreachable() -> tuple[type[BaseException], ...]:
    """Failures reaching the array or the tracker (one line, exit 3), as ``tilenet run``."""
    from firmware_proto.link import LinkError
    from firmware_proto.session import SessionError
    from tilenet.tracking import TrackingError

    return (LinkError, SessionError, TrackingError, TimeoutError, OSError)


def _contexts(task: Any, geometry: Any, config: Any) -> list[tuple[Any, Any]]:
    from tilenet.control import ControllerContext, controller_name_for, make_controller
    from tilenet.regions import RegionPartition

    part = RegionPartition(geometry)
    out = []
    for o in task.objects:
        ctx = ControllerContext(geometry, part, o.kind, o.id, o.target, config)
        name = controller_name_for(o.kind, o.controller, task.controllers)
        try:
            out.append((o, make_controller(ctx, name)))
        except ValueError as exc:
            raise UsageError(f"object {o.id}: {exc}") from None
    return out


def _dry_run(task: Any, geometry: Any, config: Any, *, as_json: bool) -> int:
    from tilenet.cooperative import Agent, plan_cooperative
    from tilenet.regions import RegionPartition

    part = RegionPartition(geometry)
    agents = []
    for o, ctl in _contexts(task, geometry, config):
        start = part.region_at(*o.start)
        assert start is not None  # checked
        agents.append(
            Agent(o.id, start, ctl.target_region, ctl.planner, parks=task.on_arrival == "park")
        )
    plan = plan_cooperative(agents, sequential=task.mode == "sequential")
    report = {
        "order": list(plan.order),
        "unplanned": {str(k): v for k, v in plan.unplanned.items()},
        "paths": {
            str(k): {
                "path": [str(r) for r in p.regions],
                "waits": p.waits,
                "resolution": p.resolution,
            }
            for k, p in plan.paths.items()
        },
    }
    if as_json:
        print(json.dumps(report, indent=2))
    else:
        print(f"cooperative plan for {len(agents)} objects (priority order {list(plan.order)}):")
        for k, p in plan.paths.items():
            print(
                f"  object {k} [{p.resolution}, {p.waits} waits]: "
                + " → ".join(map(str, p.regions))
            )
        for k, why in plan.unplanned.items():
            print(f"  object {k}: no plan: {why}")
        print("dry run: nothing was moved (the array was not contacted)")
    return 0 if not plan.unplanned else 1


async def _run_fleet(
    args: argparse.Namespace, task: Any, geometry: Any, config: Any, transform: Any
) -> int:
    from firmware_proto.link import open_link
    from firmware_proto.session import HostSession
    from tilenet.coordinator import open_recorder
    from tilenet.coordinator.fleet import FleetCoordinator
    from tilenet.host import DEFAULT_RETRY, ArrayClient
    from tilenet.tracking import tracker_from_url

    controllers = _contexts(task, geometry, config)
    header = {"rows": geometry.rows, "cols": geometry.cols, "objects": len(controllers)}
    recorder = open_recorder(args.record, header=header) if args.record else None
    link = await open_link(args.port)
    try:
        async with (
            HostSession(link, retry=DEFAULT_RETRY) as session,
            contextlib.AsyncExitStack() as stack,
        ):
            client = ArrayClient(
                session,
                root=args.root if args.root is not None else (0, 0),
                root_yaw=args.root_yaw,
                grid=(geometry.rows, geometry.cols),
            )
            fleet = FleetCoordinator(
                client,
                geometry,
                config,
                mode=task.mode,
                on_arrival=task.on_arrival,
                recorder=recorder,
            )
            await fleet.setup()
            now = asyncio.get_running_loop().time()
            for o, ctl in controllers:
                tracker = tracker_from_url(args.tracker, object_id=o.id, array_from_mocap=transform)
                await stack.enter_async_context(tracker)
                fleet.add_object(o, ctl, tracker, now)
            outcome = await fleet.run(max_time_s=args.max_time)
    finally:
        await link.close()
        if recorder is not None:
            recorder.close()
    if args.json:
        print(
            json.dumps({**outcome.to_dict(), "per_object": [o.to_dict() for o in outcome.objects]})
        )
    else:
        makespan = "—" if outcome.makespan_s is None else f"{outcome.makespan_s:.1f} s"
        print(f"{outcome.reached}/{len(outcome.objects)} reached; makespan {makespan}")
        _print_objects(outcome)
    return EXIT_REACHED if outcome.all_reached else EXIT_NOT_REACHED
