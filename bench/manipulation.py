"""The manipulation results table, closed loop in simulation, with one command.

    python bench/manipulation.py --out out/bench            # everything (~20-40 min on 2 cores)
    python bench/manipulation.py --quick                    # 2 starts per task, 1 seed
    python bench/manipulation.py --only cube --phi-meaning plate_tilt
    python bench/manipulation.py --physics mujoco --quick --only cube   # the [mujoco] extra
    python bench/manipulation.py --ray auto                 # on the Ray cluster of this machine
    python bench/manipulation.py --physics sheet --phi-meaning plate_tilt   # the deformable sheet
    python bench/manipulation.py --speed                    # closed-loop speed, sheet vs 2.5D

The runs are the sweep ``bench/manipulation.toml`` (:mod:`sim.sweep`, the same
engine as ``tilenet sweep``): a local process pool (``--workers``) or Ray
(``--ray``); one JSON line per run in ``--out``/``NAME.jsonl`` as it finishes
(started afresh each time unless ``--resume``).

Every run is a full closed loop (:func:`sim.closed_loop.simulate`): the coordinator
talking the wire protocol to real tile agents on the simulated bus, the motor
model, the 2.5D surface physics and the ground-truth tracker, in virtual time
(deterministic for a seed). Tasks (the paper's "Object Manipulation Experiments"):

* ``puck-cycle``   puck tile to tile round the 2×2, three cycles (12 legs), 3 seeds;
* ``sphere-cycle`` sphere strip to strip through the material round the centre,
  three cycles, tiles discouraged in the plan (``inter_tile_to_tile`` ×5), 3 seeds;
* ``puck-material-cycle``, ``sphere-tile-cycle``  the other transport mode for
  each (the paper: every object could use both), 3 seeds;
* ``cube``         cube to (150.5, −110.5) from 8 starts;
* ``tetrahedron``  tetrahedron to (−155.5, 115.5) from 8 starts;
* ``cube-4x4``     cube across a 4×4 array to (411.5, −371.5) from 4 starts;
* ``cube-untuned-gains``  the cube task from 2 starts with the controller's
  first, untuned centring gains (φ ≤ 0.15 rad; to show why they were changed).

every run with tracker noise 0.3 mm and latency 10 ms (``[sweep.set]`` of the file), each
under both readings of the pose table's φ (``polar``: the wire meaning,
the 25° entries saturate; ``plate_tilt``: halved under the mirror model).

Centring gains: the controller's first PID limit φ ≤ 0.15 rad is a plate tilt of
0.30 rad (17.2°) under the mirror model, below the friction angle of the
simulated sliders (atan 0.35 = 19.3°), so a sticking cube is never moved by
it. The bench uses ``phi_max_rad = 0.20`` (plate tilt 22.9°, just past the
friction angle), ``ki = 0.004 rad/(mm·s)``, ``kd = 0.004 rad·s/mm``,
``integral_limit = 100 mm·s`` (``docs/sim_controller.toml``) for every task but
``cube-untuned-gains``. They were chosen on this bench's own cube and
tetrahedron tasks among three candidates (φ_max 0.25 with kd 0.002 let sliders
overshoot off the tile: 25/32; these: 31/32), so they are tuned, not predicted;
they are now the controller's defaults (``tilenet.control.CentringGains``).

Controllers: every object gets the one of its class
(:func:`tilenet.control.controller_name_for`): the paper's machine for the
sliders, the rolling controller (:mod:`tilenet.control.rolling`) for the
sphere; the table names it.

``--speed`` instead measures the closed loop's speed (after loading the
sheet's compiled kernels, which would otherwise count): 10 simulated seconds of
the puck's tile cycle on 2×2 and of the cube crossing a 4×4, each under the
2.5D model and the sheet, one after the other in this process: simulated
seconds per wall second and per CPU second (this process), with the load
average; the ratios sheet/2.5D are from the same run (``manipulation_speed.json``).

Writes ``manipulation.json`` (every run, without trajectories),
``manipulation.md`` (the table) and one trajectory figure per task and φ
reading into ``--out``/``manipulation/``. Prints the table. Figures are
measured in virtual time; wall time per run is reported alongside.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim.physics.backends import PHYSICS_BACKENDS, backend_available
from sim.sweep import EngineError, Job, ResultStore, load_sweep, open_engine, run_sweep
from tilenet.control import controller_name_for
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionId, RegionPartition

#: The runs of this bench (tasks, starts, seeds, controller settings): a sweep file.
SWEEP_FILE = Path(__file__).with_suffix(".toml")
#: The tuned controller settings (centring gains), shared with ``tilenet sim run --config``.
SIM_CONFIG_FILE = Path(__file__).resolve().parents[1] / "docs" / "sim_controller.toml"
TASKS = (
    "puck-cycle",
    "sphere-cycle",
    "puck-material-cycle",
    "sphere-tile-cycle",
    "cube",
    "tetrahedron",
    "cube-4x4",
    "cube-untuned-gains",
)
MEANINGS = ("polar", "plate_tilt")


def jobs(
    tasks: Sequence[str],
    meanings: Sequence[str],
    *,
    quick: bool,
    overrides: dict[str, Any] | None = None,
) -> list[Job]:
    """The bench's runs from :data:`SWEEP_FILE`: ``quick`` keeps 2 starts and 1 seed."""
    sweep = load_sweep(SWEEP_FILE)
    return [
        j
        for j in sweep.jobs(
            only=tasks,
            max_starts=2 if quick else None,
            max_seeds=1 if quick else None,
            overrides=overrides,
        )
        if j.params["grid"].get("phi_meaning") in meanings
    ]


def result_row(record: dict[str, Any]) -> dict[str, Any]:
    """One finished run as the bench reports it (a line of ``manipulation.json``)."""
    params, res = record["params"], record["result"]
    if str(params["task_label"]).startswith("point to"):
        label = f"from ({params['start'][0]}, {params['start'][1]})"
    else:
        label = f"seed {params['seed']}"
    return {
        "task": params["task"],
        "label": label,
        "phi_meaning": res["phi_meaning"],
        "controller": controller_name_for(str(params["object"]), params.get("controller_name")),
        "reached": res["reached"],
        "legs_reached": res["legs_reached"],
        "legs": res["legs"],
        "time_s": res["time_s"],
        "wall_s": res["wall_s"],
        "last_phase": res["last_phase"],
        "last_reason": res["last_reason"],
        "saturated": res["saturated"],
        "poses_taken": res["poses_taken"],
        "final_position": res["final_position"],
        "start": list(params["start"]),
        "targets": [list(t) for t in params["targets"]],
        "rows": params["array"][0],
        "trajectory_xy": res["trajectory_xy"],
        "path": res["path"],
    }


def table(results: list[dict[str, Any]]) -> str:
    rows = [
        "| object / task | φ reading | controller | runs | successes | median time (s) | "
        "wall per run (s) | how failures ended |",
        "|---|---|---|---|---|---|---|---|",
    ]
    order = {t: i for i, t in enumerate(TASKS)}
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault((r["task"], r["phi_meaning"]), []).append(r)

    def key(kv: tuple[tuple[str, str], Any]) -> tuple[int, int]:
        return (order[kv[0][0]], MEANINGS.index(kv[0][1]))

    for (task, meaning), rs in sorted(groups.items(), key=key):
        ok = [r for r in rs if r["reached"]]
        med = f"{statistics.median(r['time_s'] for r in ok):.1f}" if ok else "—"
        wall = statistics.median(r["wall_s"] for r in rs)
        fails = [
            f"{r['last_phase']} ({r['legs_reached']}/{r['legs']} legs)"
            if r["legs"] > 1
            else str(r["last_phase"])
            for r in rs
            if not r["reached"]
        ]
        how = ", ".join(sorted(set(fails), key=fails.index)) if fails else "—"
        rows.append(
            f"| {_TASK_NAMES[task]} | {meaning} | {rs[0].get('controller', '?')} "
            f"| {len(rs)} | {len(ok)} | {med} "
            f"| {wall:.1f} | {how} |"
        )
    return "\n".join(rows)


_TASK_NAMES = {
    "puck-cycle": "puck, tile-to-tile cycle ×3 (2×2)",
    "sphere-cycle": "sphere, material cycle ×3 (2×2)",
    "puck-material-cycle": "puck, material cycle ×3 (2×2)",
    "sphere-tile-cycle": "sphere, tile-to-tile cycle ×3 (2×2)",
    "cube": "cube → (150.5, −110.5) (2×2)",
    "tetrahedron": "tetrahedron → (−155.5, 115.5) (2×2)",
    "cube-4x4": "cube → (411.5, −371.5) (4×4)",
    "cube-untuned-gains": "cube → (150.5, −110.5), untuned PID gains",
}


def centre_drift(result: dict[str, Any]) -> dict[str, float] | None:
    """The object's drift along the strips it passed through: for every
    trajectory sample inside a strip, its offset (mm) from the strip's middle
    along the strip, positive toward the array's centre (the paper's Fig. 8
    shows the puck drifting that way). Mean, and the share of samples on the
    centre's side; None without a strip sample."""
    import math

    from tilenet.regions import RegionKind

    n = result["rows"]
    part = RegionPartition(ArrayGeometry(rows=n, cols=n))
    x0, x1, y0, y1 = part.outline
    mid = ((x0 + x1) / 2, (y0 + y1) / 2)
    offsets: list[float] = []
    for x, y in result["trajectory_xy"]:
        rid = part.region_at(x, y)
        if rid is None or rid.kind is not RegionKind.INTER_TILE:
            continue
        (ax, ay), (bx, by) = (part.region(RegionId.tile(*t)).centre for t in rid.tiles)
        ux, uy = by - ay, -(bx - ax)  # along the strip
        norm = math.hypot(ux, uy)
        cx, cy = part.region(rid).centre
        if ux * (mid[0] - cx) + uy * (mid[1] - cy) < 0:
            ux, uy = -ux, -uy
        offsets.append(((x - cx) * ux + (y - cy) * uy) / norm)
    if not offsets:
        return None
    return {
        "mean_mm": statistics.fmean(offsets),
        "toward_centre": sum(o > 0 for o in offsets) / len(offsets),
        "samples": float(len(offsets)),
    }


def figures(results: list[dict[str, Any]], folder: Path) -> list[Path]:
    import numpy as np

    from apps.sim_run_figure import FigureUnavailable, Track, plot_trajectories

    out: list[Path] = []
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault((r["task"], r["phi_meaning"]), []).append(r)
    for (task, meaning), rs in groups.items():
        n = rs[0]["rows"]
        part = RegionPartition(ArrayGeometry(rows=n, cols=n))
        tracks = [
            Track(
                np.asarray(r["trajectory_xy"], dtype=np.float64).reshape(-1, 2),
                tuple(r["start"]),
                [tuple(t) for t in r["targets"]],
                r["reached"],
            )
            for r in rs
        ]
        ok = sum(r["reached"] for r in rs)
        title = f"{_TASK_NAMES[task]}, φ {meaning}: {ok}/{len(rs)} reached"
        try:
            out.append(
                plot_trajectories(part, tracks, folder / f"{task}_{meaning}.png", title=title)
            )
        except FigureUnavailable as exc:
            print(f"no figures: {exc}", file=sys.stderr)
            break
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--only", action="append", choices=TASKS, default=None, help="task(s)")
    ap.add_argument("--phi-meaning", action="append", choices=MEANINGS, default=None)
    ap.add_argument("--quick", action="store_true", help="2 starts per task, one seed")
    ap.add_argument("--workers", type=int, default=2, help="parallel processes (2)")
    ap.add_argument("--ray", default=None, metavar="auto|ADDRESS", help="run on a Ray cluster")
    ap.add_argument("--resume", action="store_true", help="keep the runs already finished")
    ap.add_argument(
        "--physics",
        choices=PHYSICS_BACKENDS,
        default="25d",
        help="surface physics (25d; mujoco needs the [mujoco] extra and writes "
        "manipulation_mujoco.*)",
    )
    ap.add_argument(
        "--pose-rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="how often the physics reads the motors' poses (100 Hz)",
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="simulated seconds allowed per run, replacing each task's own",
    )
    ap.add_argument(
        "--speed", action="store_true", help="measure closed-loop speed (sheet vs 2.5D) only"
    )
    args = ap.parse_args(argv)
    if args.speed:
        return speed(args.out)
    if not backend_available(args.physics):
        ap.error(
            f"physics backend {args.physics!r} is not installed: pip install 'tilenet[mujoco]'"
        )
    overrides: dict[str, Any] = {"physics": args.physics, "pose_rate_hz": args.pose_rate}
    if args.timeout is not None:
        overrides["timeout_s"] = args.timeout
    todo = jobs(
        args.only or TASKS, args.phi_meaning or MEANINGS, quick=args.quick, overrides=overrides
    )
    name = "manipulation" if args.physics == "25d" else f"manipulation_{args.physics}"
    if args.pose_rate != 100.0:
        name += f"_{args.pose_rate:g}hz"
    store = ResultStore(args.out / f"{name}.jsonl")
    if not args.resume:
        store.clear()
    try:
        engine = open_engine(args.ray, args.workers)
    except EngineError as exc:
        ap.error(str(exc))
    t0 = time.perf_counter()

    def show(record: dict[str, Any]) -> None:
        if record["status"] != "ok":
            print(f"ERROR {record['name']}: {record['error']}", flush=True)
            return
        res = result_row(record)
        mark = "ok  " if res["reached"] else "FAIL"
        print(
            f"{mark} {res['task']:<18} {res['phi_meaning']:<10} {res['label']:<24} "
            f"{res['time_s']:6.1f} s sim {res['wall_s']:6.1f} s wall  "
            f"{res['last_phase']}: {res['last_reason']}",
            flush=True,
        )

    try:
        report = run_sweep(todo, store, engine, on_record=show)
    finally:
        engine.close()
    total = time.perf_counter() - t0
    results = [result_row(r) for r in report.records]
    folder = args.out / name
    folder.mkdir(parents=True, exist_ok=True)
    figs = figures(results, folder)
    md = table(results)
    for r in results:
        if r["task"].startswith("puck"):
            r["centre_drift"] = centre_drift(r)
            if r["centre_drift"]:
                d = r["centre_drift"]
                print(
                    f"drift {r['task']} {r['label']}: {d['mean_mm']:+.1f} mm along the strips "
                    f"(+ = toward the centre), {100 * d['toward_centre']:.0f} % of "
                    f"{d['samples']:.0f} samples on the centre's side"
                )
    slim = [{k: v for k, v in r.items() if k != "trajectory_xy"} for r in results]
    (args.out / f"{name}.json").write_text(json.dumps({"wall_s": total, "runs": slim}, indent=1))
    (args.out / f"{name}.md").write_text(md + "\n")
    print()
    print(md)
    print(f"\n{len(results)} runs in {total:.0f} s wall; figures: {', '.join(map(str, figs))}")
    return 1 if report.errors else 0


def _speed_spec(rows: int, physics: str) -> Any:
    from sim.closed_loop import SimRunSpec, cycle_targets
    from sim.physics import ObjectKind
    from tilenet.control import load_controller_config

    cfg = load_controller_config(SIM_CONFIG_FILE)
    if rows == 2:
        part = RegionPartition(ArrayGeometry(rows=2, cols=2))
        targets = tuple(cycle_targets(part, "tiles", 1))
        obj, start = ObjectKind.PUCK, targets[-1]
    else:
        obj, start, targets = ObjectKind.CUBE, (-391.5, 391.5), ((411.5, -371.5),)
    return SimRunSpec(
        rows=rows,
        cols=rows,
        object=obj,
        start=start,
        targets=targets,
        physics=physics,
        phi_meaning="plate_tilt",
        controller=cfg,
        timeout_s=SPEED_SIM_S,
        noise_mm=0.3,
        latency_s=0.01,
    )


#: Simulated seconds per speed run (every run times out: none reaches its goal in it).
SPEED_SIM_S = 10.0


def speed(out: Path) -> int:
    """The ``--speed`` runs (module docstring); prints and writes ``manipulation_speed.json``."""
    import logging
    import os

    import structlog

    from sim.closed_loop import simulate

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    # Warm up: load (or compile) the sheet's numba kernels before any clock starts.
    from sim.physics.backends import make_physics

    make_physics("sheet", ArrayGeometry(rows=2, cols=2)).step(1e-3)
    rows_out: list[dict[str, Any]] = []
    for rows in (2, 4):
        for physics in ("25d", "sheet"):
            load0 = os.getloadavg()[0]
            cpu0, wall0 = time.process_time(), time.perf_counter()
            res = simulate(_speed_spec(rows, physics))
            cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
            row = {
                "array": f"{rows}x{rows}",
                "physics": physics,
                "sim_s": res.time_s,
                "wall_s": wall,
                "cpu_s": cpu,
                "sim_per_wall": res.time_s / wall,
                "sim_per_cpu": res.time_s / cpu,
                "load_before": load0,
                "load_after": os.getloadavg()[0],
            }
            rows_out.append(row)
            print(
                f"{row['array']} {physics:<6} {res.time_s:5.1f} sim s in {wall:6.1f} wall s "
                f"({row['sim_per_wall']:.2f}×) / {cpu:6.1f} CPU s ({row['sim_per_cpu']:.2f}×), "
                f"load {load0:.1f} → {row['load_after']:.1f}",
                flush=True,
            )
    for shape in ("2x2", "4x4"):
        a, b = (r for r in rows_out if r["array"] == shape)
        ratio = (b["cpu_s"] / b["sim_s"]) / (a["cpu_s"] / a["sim_s"])
        print(f"{shape}: sheet / 2.5D CPU per simulated s = {ratio:.1f}×")
    out.mkdir(parents=True, exist_ok=True)
    (out / "manipulation_speed.json").write_text(json.dumps(rows_out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
