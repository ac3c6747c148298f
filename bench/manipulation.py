"""The manipulation results table, closed loop in simulation, with one command.

    python bench/manipulation.py --out out/bench            # everything (~20-40 min on 2 cores)
    python bench/manipulation.py --quick                    # 2 starts per task, 1 seed
    python bench/manipulation.py --only cube --phi-meaning plate_tilt
    python bench/manipulation.py --physics mujoco --quick --only cube   # the [mujoco] extra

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

every run with tracker noise 0.3 mm and latency 10 ms (:data:`NOISE_MM`, :data:`LATENCY_S`), each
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

Writes ``manipulation.json`` (every run, without trajectories),
``manipulation.md`` (the table) and one trajectory figure per task and φ
reading into ``--out``/``manipulation/``. Prints the table. Figures are
measured in virtual time; wall time per run is reported alongside.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.closed_loop import CycleKind, SimRunSpec, cycle_targets, simulate
from sim.physics import ObjectKind
from sim.physics.backends import PHYSICS_BACKENDS, backend_available
from tilenet.control import CentringGains, ControllerConfig, load_controller_config
from tilenet.geometry import ArrayGeometry
from tilenet.planning import PlanningWeights, TransitionWeights
from tilenet.regions import RegionPartition

#: The tuned controller settings (centring gains), shared with ``tilenet sim run --config``.
SIM_CONFIG_FILE = Path(__file__).resolve().parents[1] / "docs" / "sim_controller.toml"
SIM_CONFIG = load_controller_config(SIM_CONFIG_FILE)
SIM_GAINS = SIM_CONFIG.centring
#: The controller's first centring gains, before the bench tuned them.
UNTUNED = ControllerConfig(
    centring=CentringGains(
        phi_max_rad=0.15, ki_rad_per_mm_s=0.001, kd_rad_s_per_mm=0.002, integral_limit_mm_s=50.0
    )
)
ROLLING_CONFIG = ControllerConfig(
    centring=SIM_GAINS,
    planning=PlanningWeights(transition=TransitionWeights(inter_tile_to_tile=5.0)),
)

#: Tracker realism for every run: OptiTrack-like noise (mm) and capture-to-host
#: latency (s). With them the seed matters (without, runs that differ only in
#: seed are identical: nothing else random is drawn on a fault-free bus).
NOISE_MM, LATENCY_S = 0.3, 0.01

CUBE_TARGET = (150.5, -110.5)
TETRA_TARGET = (-155.5, 115.5)
#: Starts for the cube (target on the south-east tile): three other tile centres,
#: three off-centre points on those tiles, a point on the target tile, a strip.
CUBE_STARTS: tuple[tuple[float, float], ...] = (
    (-130.5, 130.5),
    (130.5, 130.5),
    (-130.5, -130.5),
    (-155.0, 150.0),
    (110.0, 155.0),
    (-110.0, -150.0),
    (115.0, -150.0),
    (0.0, 130.5),
)
#: The tetrahedron's starts: the cube's turned by π (its target is on the north-west tile).
TETRA_STARTS = tuple((-x, -y) for x, y in CUBE_STARTS)
CUBE_4X4_TARGET = (411.5, -371.5)
CUBE_4X4_STARTS: tuple[tuple[float, float], ...] = (
    (-391.5, 391.5),
    (-130.5, 130.5),
    (130.5, -391.5),
    (-391.5, -130.5),
)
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


# The cyclic tasks on the 2×2 array: (task, object, waypoints, controller,
# timeout s, task label). Waypoints are tile centres ("tiles", the flat
# controller) or tiles and the material between them ("material").
CYCLE_TASKS: tuple[tuple[str, ObjectKind, CycleKind, ControllerConfig, float, str], ...] = (
    ("puck-cycle", ObjectKind.PUCK, "tiles", SIM_CONFIG, 200.0, "tile-to-tile"),
    ("puck-material-cycle", ObjectKind.PUCK, "material", ROLLING_CONFIG, 150.0, "material"),
    ("sphere-tile-cycle", ObjectKind.SPHERE, "tiles", SIM_CONFIG, 200.0, "tile-to-tile"),
    ("sphere-cycle", ObjectKind.SPHERE, "material", ROLLING_CONFIG, 150.0, "material"),
)


@dataclass(frozen=True)
class Job:
    task: str
    label: str
    spec: SimRunSpec


def jobs(tasks: Sequence[str], meanings: Sequence[str], *, quick: bool) -> list[Job]:
    part2 = RegionPartition(ArrayGeometry(rows=2, cols=2))
    seeds = (0,) if quick else (0, 1, 2)
    n = 2 if quick else None
    out: list[Job] = []
    for meaning in meanings:
        pm: Any = meaning
        for task, kind, region_kind, cfg, timeout_s, label in CYCLE_TASKS:
            if task not in tasks:
                continue
            targets = tuple(cycle_targets(part2, region_kind, 3))
            for seed in seeds:
                spec = SimRunSpec(
                    object=kind,
                    start=targets[-1],
                    targets=targets,
                    seed=seed,
                    phi_meaning=pm,
                    controller=cfg,
                    timeout_s=timeout_s,
                    task=f"{label} cycle ×3",
                    noise_mm=NOISE_MM,
                    latency_s=LATENCY_S,
                )
                out.append(Job(task, f"seed {seed}", spec))
        for task, kind, target, starts, rows, cfg in (
            ("cube", ObjectKind.CUBE, CUBE_TARGET, CUBE_STARTS, 2, SIM_CONFIG),
            ("tetrahedron", ObjectKind.TETRAHEDRON, TETRA_TARGET, TETRA_STARTS, 2, SIM_CONFIG),
            ("cube-4x4", ObjectKind.CUBE, CUBE_4X4_TARGET, CUBE_4X4_STARTS, 4, SIM_CONFIG),
            ("cube-untuned-gains", ObjectKind.CUBE, CUBE_TARGET, CUBE_STARTS[:2], 2, UNTUNED),
        ):
            if task not in tasks:
                continue
            chosen = starts[:n] if n else starts
            for k, start in enumerate(chosen):
                spec = SimRunSpec(
                    rows=rows,
                    cols=rows,
                    object=kind,
                    start=start,
                    targets=(target,),
                    seed=k,
                    phi_meaning=pm,
                    controller=cfg or ControllerConfig(),
                    timeout_s=90.0 if rows == 4 else 60.0,
                    task=f"point to ({target[0]}, {target[1]})",
                    noise_mm=NOISE_MM,
                    latency_s=LATENCY_S,
                )
                out.append(Job(task, f"from ({start[0]}, {start[1]})", spec))
    return out


def run_job(job: Job) -> dict[str, Any]:
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    result = simulate(job.spec)
    rec = result.to_dict()
    rec.pop("events", None)
    traj = rec.pop("trajectory")
    return {
        "task": job.task,
        "label": job.label,
        "phi_meaning": rec["spec"]["phi_meaning"],
        "reached": rec["reached"],
        "legs_reached": sum(leg["reached"] for leg in rec["legs"]),
        "legs": len(job.spec.targets),
        "time_s": rec["time_s"],
        "wall_s": rec["wall_s"],
        "last_phase": rec["legs"][-1]["phase"] if rec["legs"] else None,
        "last_reason": rec["legs"][-1]["reason"] if rec["legs"] else None,
        "saturated": rec["saturated"],
        "poses_taken": rec["poses_taken"],
        "final_position": rec["final_position"],
        "start": list(job.spec.start),
        "targets": [list(t) for t in job.spec.targets],
        "rows": job.spec.rows,
        "trajectory_xy": [[row[1], row[2]] for row in traj],
        "path": rec["path"],
    }


def table(results: list[dict[str, Any]]) -> str:
    rows = [
        "| object / task | φ reading | runs | successes | median time (s) | "
        "wall per run (s) | how failures ended |",
        "|---|---|---|---|---|---|---|",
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
            f"| {_TASK_NAMES[task]} | {meaning} | {len(rs)} | {len(ok)} | {med} "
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
    args = ap.parse_args(argv)
    if not backend_available(args.physics):
        ap.error(
            f"physics backend {args.physics!r} is not installed: pip install 'tilenet[mujoco]'"
        )
    todo = [
        dataclasses.replace(
            j,
            spec=dataclasses.replace(j.spec, physics=args.physics, pose_rate_hz=args.pose_rate),
        )
        for j in jobs(args.only or TASKS, args.phi_meaning or MEANINGS, quick=args.quick)
    ]
    name = "manipulation" if args.physics == "25d" else f"manipulation_{args.physics}"
    if args.pose_rate != 100.0:
        name += f"_{args.pose_rate:g}hz"
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        for job, res in zip(todo, pool.map(run_job, todo), strict=True):
            results.append(res)
            mark = "ok  " if res["reached"] else "FAIL"
            print(
                f"{mark} {job.task:<18} {res['phi_meaning']:<10} {job.label:<24} "
                f"{res['time_s']:6.1f} s sim {res['wall_s']:6.1f} s wall  "
                f"{res['last_phase']}: {res['last_reason']}",
                flush=True,
            )
    total = time.perf_counter() - t0
    folder = args.out / name
    folder.mkdir(parents=True, exist_ok=True)
    figs = figures(results, folder)
    md = table(results)
    slim = [{k: v for k, v in r.items() if k != "trajectory_xy"} for r in results]
    (args.out / f"{name}.json").write_text(json.dumps({"wall_s": total, "runs": slim}, indent=1))
    (args.out / f"{name}.md").write_text(md + "\n")
    print()
    print(md)
    print(f"\n{len(results)} runs in {total:.0f} s wall; figures: {', '.join(map(str, figs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
