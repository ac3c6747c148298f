"""Robustness of the two headline tasks over the uncertain physical parameters.

    python bench/physics_robustness.py --out out/bench            # sheet, 1 lap per run
    python bench/physics_robustness.py --legs 2 --no-nominal  # the shortest pass
    python bench/physics_robustness.py --laps 3 --physics 25d

Issue 10, point 4: a claim such as "the sphere cycles through the material"
must hold over the band of each parameter we do not know, not at one value.
The two headline tasks — the puck's tile-to-tile cycle (the paper's machine)
and the sphere's material cycle (the rolling controller, chosen by the
object's class) — are run at the nominal parameters and at both ends of each
band, one parameter at a time, everything else nominal (the closed loop of
:func:`sim.closed_loop.simulate`, tracker noise 0.3 mm, latency 10 ms, φ read
as plate tilt, seed 0). The bands (sources in ``sim/physics/objects.py`` and
``sim/physics/sheet_params.py``):

=================  ==============  ===============================================
parameter          band            why this band
=================  ==============  ===============================================
μ on PVC           0.25 – 0.45     PVC on hard plastics 0.3–0.4 (handbook), ±0.05
                                   beyond it; kinetic = static − 0.05 (nominal 0.35/0.30)
μ on bare rubber   0.6 – 1.0       dry rubber on smooth hard plastics 0.6–1.0;
                                   kinetic = static − 0.1 (nominal 0.8/0.7)
loss factor η      0.02 – 0.10     natural rubber tan δ at 1–10 Hz, room
                                   temperature (Gent 2012; nominal 0.05)
object mass        ×0.7 – ×1.3     printed PLA at 490–910 kg/m³ (infill 40–75 %
                                   of 1240 kg/m³) against the assumed 700
rolling resist.    0.01 – 0.05     sphere only: assumption (nominal 0.02)
=================  ==============  ===============================================

The rubber's friction and loss exist only in the ``sheet`` backend; under
``25d`` those rows are skipped. Writes ``physics_robustness.json`` and
``physics_robustness.md`` into ``--out``; prints one line per run and the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apps.progress import progress_task
from sim.closed_loop import SimRunSpec, cycle_targets, simulate
from sim.physics import ObjectKind, object_spec
from sim.physics.sheet_params import SheetMaterial
from tilenet.control import controller_name_for, load_controller_config
from tilenet.geometry import ArrayGeometry
from tilenet.planning import PlanningWeights, TransitionWeights
from tilenet.regions import RegionPartition

SIM_CONFIG_FILE = Path(__file__).resolve().parents[1] / "docs" / "sim_controller.toml"
NOISE_MM, LATENCY_S = 0.3, 0.01
#: The two headline tasks: (name, object, cycle kind, seconds allowed per lap).
TASKS: tuple[tuple[str, ObjectKind, str, float], ...] = (
    ("puck tile cycle", ObjectKind.PUCK, "tiles", 70.0),
    ("sphere material cycle", ObjectKind.SPHERE, "material", 50.0),
)
#: parameter → (low, high) of its band (see the module docstring).
BANDS: dict[str, tuple[float, float]] = {
    "mu_pvc": (0.25, 0.45),
    "mu_rubber": (0.6, 1.0),
    "loss": (0.02, 0.10),
    "mass_scale": (0.7, 1.3),
    "rolling_resistance": (0.01, 0.05),
}
SHEET_ONLY = ("mu_rubber", "loss")


@dataclass(frozen=True)
class Case:
    task: str
    parameter: str  # "nominal" or a key of BANDS
    value: float | None
    spec: SimRunSpec


def _varied(kind: ObjectKind, parameter: str, value: float) -> dict[str, Any]:
    """SimRunSpec fields that set ``parameter`` to ``value`` for ``kind``."""
    obj = object_spec(kind)
    if parameter == "mu_pvc":
        return {"object_params": dataclasses.replace(obj, mu_static=value, mu_kinetic=value - 0.05)}
    if parameter == "mass_scale":
        return {"object_params": dataclasses.replace(obj, mass=obj.mass * value)}
    if parameter == "rolling_resistance":
        return {"object_params": dataclasses.replace(obj, rolling_resistance=value)}
    material = SheetMaterial()
    if parameter == "mu_rubber":
        material = dataclasses.replace(
            material, mu_rubber_static=value, mu_rubber_kinetic=value - 0.1
        )
    elif parameter == "loss":
        material = dataclasses.replace(material, rubber_loss=value)
    else:
        raise ValueError(f"unknown parameter {parameter!r}: expected one of {', '.join(BANDS)}")
    return {"physics_options": {"material": material}}


def cases(physics: str, laps: int, legs: int | None = None, *, nominal: bool = True) -> list[Case]:
    """Every run: each task at the nominal parameters (unless not ``nominal``)
    and at both ends of each band, ``laps`` laps or only the first ``legs`` legs."""
    part = RegionPartition(ArrayGeometry(rows=2, cols=2))
    base_cfg = load_controller_config(SIM_CONFIG_FILE)
    out: list[Case] = []
    for name, kind, cycle, per_lap_s in TASKS:
        targets = tuple(cycle_targets(part, cycle, laps))  # type: ignore[arg-type]
        if legs is not None:
            targets = targets[:legs]
        cfg = base_cfg
        if cycle == "material":
            weights = PlanningWeights(transition=TransitionWeights(inter_tile_to_tile=5.0))
            cfg = cfg.model_copy(update={"planning": weights})
        base = SimRunSpec(
            object=kind,
            start=targets[-1],
            targets=targets,
            physics=physics,
            phi_meaning="plate_tilt",
            controller=cfg,
            timeout_s=per_lap_s * len(targets) / 4,
            noise_mm=NOISE_MM,
            latency_s=LATENCY_S,
            task=f"{name}, {len(targets)} legs",
        )
        if nominal:
            out.append(Case(name, "nominal", None, base))
        for parameter, band in BANDS.items():
            if parameter == "rolling_resistance" and kind is not ObjectKind.SPHERE:
                continue
            if parameter in SHEET_ONLY and physics != "sheet":
                continue
            for value in band:
                spec = dataclasses.replace(base, **_varied(kind, parameter, value))
                out.append(Case(name, parameter, value, spec))
    return out


def run_case(case: Case) -> dict[str, Any]:
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    cpu0 = time.process_time()
    rec = simulate(case.spec).to_dict()
    legs = rec["legs"]
    failed = next((leg for leg in legs if not leg["reached"]), None)
    return {
        "task": case.task,
        "parameter": case.parameter,
        "value": case.value,
        "controller": controller_name_for(case.spec.object.value, case.spec.controller_name),
        "reached": rec["reached"],
        "legs_reached": sum(leg["reached"] for leg in legs),
        "legs": len(case.spec.targets),
        "time_s": rec["time_s"],
        "wall_s": rec["wall_s"],
        "cpu_s": time.process_time() - cpu0,
        "failure": None if failed is None else f"{failed['phase']}: {failed['reason']}",
    }


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| task | parameter | value | controller | legs reached | reached | time (s) | failure |",
        "|---|---|---|---|---|---|---|---|",
    ]
    order = ["nominal", *BANDS]
    rows = sorted(rows, key=lambda r: (r["task"], order.index(r["parameter"]), r["value"] or 0.0))
    for r in rows:
        value = "—" if r["value"] is None else f"{r['value']:g}"
        lines.append(
            f"| {r['task']} | {r['parameter']} | {value} | {r['controller']} "
            f"| {r['legs_reached']}/{r['legs']} | {'yes' if r['reached'] else 'no'} "
            f"| {r['time_s']:.1f} | {r['failure'] or '—'} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--physics", choices=("sheet", "25d"), default="sheet")
    ap.add_argument("--laps", type=int, default=1, help="laps per run (1)")
    ap.add_argument("--legs", type=int, default=None, help="only the first N legs of the laps")
    ap.add_argument(
        "--no-nominal", action="store_true", help="skip the nominal runs (the bench has them)"
    )
    ap.add_argument(
        "--only",
        action="append",
        choices=[*BANDS, "nominal"],
        default=None,
        help="only these parameters, in this order (default: all)",
    )
    ap.add_argument(
        "--sphere-first", action="store_true", help="the sphere's runs before the puck's"
    )
    ap.add_argument("--workers", type=int, default=2, help="parallel processes (2)")
    args = ap.parse_args(argv)
    if args.laps < 1 or args.workers < 1 or (args.legs is not None and args.legs < 1):
        ap.error("--laps, --legs and --workers must be at least 1")
    todo = cases(args.physics, args.laps, args.legs, nominal=not args.no_nominal)
    if args.only:
        todo = sorted(
            (c for c in todo if c.parameter in args.only),
            key=lambda c: args.only.index(c.parameter),
        )
    if args.sphere_first:
        todo.sort(key=lambda c: c.spec.object is not ObjectKind.SPHERE)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with (
        ProcessPoolExecutor(max_workers=args.workers) as pool,
        progress_task("robustness runs", len(todo)) as bar,
    ):
        futures = [pool.submit(run_case, c) for c in todo]
        for fut in as_completed(futures):
            r = fut.result()
            rows.append(r)
            bar.advance()
            value = "" if r["value"] is None else f"{r['value']:g}"
            print(
                f"{'ok  ' if r['reached'] else 'FAIL'} {r['task']:<22} {r['parameter']:<18} "
                f"{value:<6} {r['legs_reached']}/{r['legs']} legs {r['time_s']:6.1f} s sim "
                f"{r['wall_s']:6.1f} s wall {r['cpu_s']:6.1f} s CPU  {r['failure'] or ''}",
                flush=True,
            )
    total = time.perf_counter() - t0
    md = table(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {
        "physics": args.physics,
        "laps": args.laps,
        "legs": args.legs,
        "wall_s": total,
        "bands": BANDS,
    }
    (args.out / "physics_robustness.json").write_text(json.dumps({**meta, "runs": rows}, indent=1))
    (args.out / "physics_robustness.md").write_text(md + "\n")
    print()
    print(md)
    print(f"\n{len(rows)} runs in {total:.0f} s wall ({args.physics}, {todo[0].spec.task})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
