"""``tilenet sweep``: a grid of closed-loop runs, on a local process pool or a Ray cluster.

    tilenet sweep bench/manipulation.toml                    # every run, local pool
    tilenet sweep TASKS.toml --workers 2 --only cube         # one task
    tilenet sweep TASKS.toml --max-starts 2 --max-seeds 1    # a quick pass
    ray start --head --num-cpus 2                            # a Ray cluster here, then
    tilenet sweep TASKS.toml --ray auto                      #   (or --ray 127.0.0.1:6379)

The sweep file (TOML) lists tasks — one object point to point or round a
cycle, or several objects at once — and the grid to run them over: starts ×
seeds × values of controller, object or run parameters (see
``sim/sweep/spec.py`` for every key). Every run is a whole closed loop in
virtual time (deterministic: the same run gives the same outcome on any
engine). Results go to ``--out`` (default ``out/sweep``): ``NAME.jsonl`` gets
one JSON line per run as it finishes, and a sweep started again with the same
file skips the runs already there (``--fresh`` starts over); at the end
``NAME.md`` (the summary table, also printed), ``NAME.png`` (its figure) and
``NAME.json`` (the figures of this invocation: runs, skipped, wall time, runs
per hour, engine). Progress: a bar on a terminal, plain lines otherwise.

Engines: a local process pool (``--workers``, default every CPU), or Ray with
``--ray auto`` (the cluster this machine is in) or ``--ray ADDRESS`` — Ray is
the optional extra ``pip install 'tilenet[ray]'``.

Exit status (:mod:`apps.exit_codes`): 0 every run finished; 1 some run raised
(its error is in the results file); 2 a bad sweep file or argument; 3 the Ray
cluster is unavailable; 130 interrupted (finished runs kept).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from apps.cli import UsageError, add_command
from apps.exit_codes import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    EXIT_UNREACHABLE,
    epilog,
)
from apps.progress import progress
from apps.runner import sigterm_as_interrupt
from apps.values import input_file, integer, make_output_dir

EXIT_ERRORS, EXIT_ENGINE = EXIT_FAILED, EXIT_UNREACHABLE

DESCRIPTION = """\
A grid of closed-loop runs (objects x starts x seeds x parameter values) from a
sweep file, on a local process pool (default) or a Ray cluster (--ray).

Every run is a whole closed loop in virtual time, deterministic: the same run
gives the same outcome on any engine. --out DIR (default out/sweep) gets
NAME.jsonl, one JSON line per run as it finishes; the same command again skips
the runs already there (--fresh starts over). At the end NAME.md (the summary
table, also printed), NAME.png (its figure) and NAME.json (runs, skipped, wall
time, runs per hour, engine). Progress: a bar on a terminal, plain lines
otherwise. Ray is the optional extra: pip install 'tilenet[ray]'.

Examples:
  tilenet sweep bench/sweep.toml                     # every run, local pool
  tilenet sweep bench/sweep.toml --workers 1 --only cube-hop
  tilenet sweep bench/manipulation.toml --max-starts 2 --max-seeds 1
  ray start --head --num-cpus 2 && tilenet sweep bench/sweep.toml --ray auto
"""

_COUNT = integer(1, 1_000_000)


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "sweep",
        help="a grid of closed-loop runs (local process pool, or Ray)",
        description=DESCRIPTION,
        epilog=epilog(
            ok="every run finished",
            failed="some run raised (its error is in the results file)",
            uses=(EXIT_OK, EXIT_FAILED, EXIT_UNREACHABLE, EXIT_SIGINT, EXIT_SIGTERM),
        ),
    )
    p.add_argument("tasks", type=input_file, metavar="TASKS.toml", help="the sweep file")
    p.add_argument(
        "--out", type=Path, default=Path("out/sweep"), metavar="DIR", help="output folder"
    )
    p.add_argument(
        "--workers", type=_COUNT, default=None, metavar="N", help="runs at once (every CPU)"
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="auto|ADDRESS",
        help="run on a Ray cluster: auto (this machine's) or its address (127.0.0.1:6379)",
    )
    p.add_argument("--only", action="append", default=[], metavar="TASK", help="only this task")
    p.add_argument(
        "--max-starts", type=_COUNT, default=None, metavar="N", help="first N starts per task"
    )
    p.add_argument(
        "--max-seeds", type=_COUNT, default=None, metavar="N", help="first N seeds per task"
    )
    p.add_argument("--limit", type=_COUNT, default=None, metavar="N", help="the first N runs")
    p.add_argument("--fresh", action="store_true", help="forget earlier results and start over")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.sweep import EngineError, ResultStore, load_sweep, open_engine, run_sweep
    from tilenet.geometry import ConfigError

    try:
        sweep = load_sweep(args.tasks)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    unknown = sorted(set(args.only) - {t.name for t in sweep.tasks})
    if unknown:
        names = ", ".join(t.name for t in sweep.tasks)
        raise UsageError(f"--only: no task {unknown[0]!r} in {args.tasks}: expected one of {names}")
    make_output_dir(args.out, "--out")
    jobs = sweep.jobs(only=args.only, max_starts=args.max_starts, max_seeds=args.max_seeds)
    jobs = jobs[: args.limit] if args.limit else jobs
    store = ResultStore(args.out / f"{sweep.name}.jsonl")
    if args.fresh:
        store.clear()
    try:
        engine = open_engine(args.ray, args.workers)
    except EngineError as exc:
        print(f"tilenet sweep: error: {exc}", file=sys.stderr)
        return EXIT_ENGINE
    done = len({j.key for j in jobs} & set(store.finished()))
    if done:
        print(f"{done} of {len(jobs)} runs already in {store.path}: skipped", file=sys.stderr)
    signals: list[int] = []
    try:
        with sigterm_as_interrupt() as signals:
            report = run_sweep(
                jobs,
                store,
                engine,
                progress=lambda it, total, label: progress(
                    it, total, f"{sweep.name} ({label})", enabled=not args.json
                ),
            )
    except KeyboardInterrupt:
        how = "SIGTERM" if signals else "SIGINT"
        print(
            f"tilenet sweep: stopped ({how}); finished runs are kept in {store.path} "
            "(run the same command to go on)",
            file=sys.stderr,
        )
        return EXIT_SIGTERM if signals else EXIT_SIGINT
    finally:
        engine.close()
    return _finish(args, sweep, report, store)


def _finish(args: argparse.Namespace, sweep: Any, report: Any, store: Any) -> int:
    from sim.sweep import summarise, summary_figure, summary_table

    rows = summarise(report.records)
    table = summary_table(rows)
    out: Path = args.out
    (out / f"{sweep.name}.md").write_text(table + "\n")
    figure = summary_figure(rows, out / f"{sweep.name}.png", title=sweep.name)
    summary = {**report.to_dict(), "results": str(store.path), "figure": str(figure)}
    (out / f"{sweep.name}.json").write_text(json.dumps(summary, indent=1))
    if args.json:
        print(json.dumps(summary))
    else:
        print(table)
        rate = report.runs_per_hour
        speed = "" if rate is None else f", {rate:.0f} runs/hour"
        print(
            f"\n{report.ran} run(s) now ({report.errors} errors), {report.skipped} skipped, "
            f"in {report.wall_s:.0f} s wall on {report.engine} ×{report.workers}{speed}; "
            f"results {store.path}" + (f", figure {figure}" if figure else "")
        )
    return EXIT_ERRORS if report.errors else EXIT_OK


def fleet_paths_figure(record: dict[str, Any], path: Path, title: str) -> Path | None:
    """Every object's path of one several-object sweep run (a record of
    :func:`sim.sweep.runner.run_job`) over the array's regions, saved as a PNG at
    ``path``; None where matplotlib is not installed."""
    import numpy as np

    from apps.sim_run_figure import FigureUnavailable, Track, plot_trajectories
    from tilenet.geometry import ArrayGeometry
    from tilenet.regions import RegionPartition

    rows, cols = record["params"]["array"]
    part = RegionPartition(ArrayGeometry(rows=rows, cols=cols))
    objects = {o["id"]: o for o in record["params"]["fleet"]["objects"]}
    reached = {o["object"]: o["reached"] for o in record["result"]["per_object"]}
    tracks = [
        Track(
            np.asarray(pts, dtype=np.float64).reshape(-1, 2),
            tuple(objects[int(k)]["start"]),
            [tuple(objects[int(k)]["target"])],
            reached.get(int(k), False),
        )
        for k, pts in record["result"]["trajectories"].items()
    ]
    try:
        return plot_trajectories(part, tracks, path, title=title, number_targets=False)
    except FigureUnavailable:  # pragma: no cover - depends on the environment
        return None
