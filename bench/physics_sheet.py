"""Validation and speed of the deformable sheet against the analytic strip, 2.5D and MuJoCo.

Prints, and writes to ``--out``/physics_sheet.json:

1. statics (mm of sag below the plate tops): a 1×2 strip under its own weight
   and under a 3 N/m line load (the 45.8 g sphere's weight spread over the
   strip's 150 mm width) — the analytic inextensible catenary, the 2.5D
   model, the sheet as a pure membrane (bending off), the sheet, the sheet at
   10 mm cells, MuJoCo (when installed); a level 2×2 at four points;
2. sensitivity of the 2×2 statics to the assumptions (PVC layout, substep);
3. a free sphere on a plate tilted 0.2 rad against 5/7·g·sin θ;
4. a sphere dropped 10 mm onto the strip: how long until it rests, per loss factor;
5. speed: simulated s per wall s (and per CPU s) of the physics stepping
   alone at 1 kHz with poses updated at 100 Hz, 2×2 and 4×4, the sheet
   against the 2.5D model in the same run, without and with one object.

    python bench/physics_sheet.py [--out out/bench] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from sim.physics import validation as v
from sim.physics.backends import backend_available, make_physics
from sim.physics.layout import PieceKind
from sim.physics.sheet_kernels import AVAILABLE as COMPILED
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from tilenet.geometry import ArrayGeometry


def statics(quick: bool) -> dict[str, Any]:
    membrane = SheetNumerics(bending_scale=0.0)
    rows: dict[str, dict[str, float | None]] = {
        "strip, own weight": {
            "catenary": v.catenary_reference(),
            "2.5D": v.strip_sag("25d"),
            "sheet, membrane": v.strip_sag("sheet", numerics=membrane),
            "sheet": v.strip_sag("sheet"),
            "sheet, 10 mm cells": None
            if quick
            else v.strip_sag("sheet", numerics=SheetNumerics(cell=10.0)),
            "MuJoCo": v.strip_sag("mujoco") if backend_available("mujoco") else None,
        },
        "strip, 3 N/m at mid-span": {
            "catenary": v.catenary_reference(3.0),
            "2.5D": None,
            "sheet, membrane": v.strip_sag("sheet", 3.0, numerics=membrane),
            "sheet": v.strip_sag("sheet", 3.0),
            "sheet, 10 mm cells": None,
            "MuJoCo": None,
        },
    }
    by_backend = {"2.5D": v.array_heights("25d"), "sheet": v.array_heights("sheet")}
    if backend_available("mujoco"):
        by_backend["MuJoCo"] = v.array_heights("mujoco")
    for point in v.POINTS_2X2:
        rows[f"2×2 {point}"] = {
            "catenary": None,
            "2.5D": by_backend["2.5D"][point],
            "sheet, membrane": None,
            "sheet": by_backend["sheet"][point],
            "sheet, 10 mm cells": None,
            "MuJoCo": by_backend.get("MuJoCo", {}).get(point),
        }
    return rows


def sensitivity() -> dict[str, dict[str, float]]:
    every = frozenset({PieceKind.PLATE, PieceKind.STRIP, PieceKind.CENTRE})
    cases: dict[str, dict[str, Any]] = {
        "default (PVC on plates and strips)": {},
        "no PVC anywhere": {"material": SheetMaterial(pvc_on=frozenset())},
        "PVC everywhere": {"material": SheetMaterial(pvc_on=every)},
        "substep 0.25 ms": {"numerics": SheetNumerics(substep=2.5e-4)},
        "30 mm overhang at the outer edges": {"numerics": SheetNumerics(margin=30.0)},
    }
    return {name: v.array_heights("sheet", **opts) for name, opts in cases.items()}


def drop(quick: bool) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for loss in (0.02, 0.05, 0.1):
        r = v.drop_decay(loss, height=10.0, duration=0.5 if quick else 1.0)
        z, t = r["z"], r["time"]
        speed = np.abs(np.gradient(z, t))
        moving = np.flatnonzero(speed > 1.0)
        out[f"loss {loss}"] = float(t[moving[-1]]) if moving.size else 0.0
    return out


def _poses(array: ArrayGeometry, t: float) -> np.ndarray:
    poses = np.empty((array.rows, array.cols, 3))
    rows, cols = np.meshgrid(np.arange(array.rows), np.arange(array.cols), indexing="ij")
    poses[..., 0] = (0.8 * t + 0.5 * (rows + cols)) % (2 * math.pi)
    poses[..., 1] = 0.04 + 0.02 * np.sin(1.3 * t + rows)
    poses[..., 2] = 90.0 + 3.0 * np.sin(0.7 * t + cols)
    return poses


def speed(backend: str, size: int, with_object: bool, seconds: float) -> dict[str, Any]:
    array = ArrayGeometry(rows=size, cols=size)
    sim = make_physics(backend, array, poses=_poses(array, 0.0))
    if with_object:
        x, y = array.tile_centre(0, 0)
        sim.place_object("puck", x + 20.0, y)
    steps = round(seconds / 1e-3)
    schedule = {k: _poses(array, k * 1e-3) for k in range(0, steps, 10)}
    wall, cpu = time.perf_counter(), time.process_time()
    for k in range(steps):
        if k in schedule:
            sim.set_plate_poses(schedule[k])
        sim.step(1e-3)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {
        "backend": backend,
        "array": f"{size}x{size}",
        "object": with_object,
        "simulated_s": seconds,
        "realtime_wall": seconds / wall,
        "realtime_cpu": seconds / cpu,
    }


def _fmt(x: float | None) -> str:
    return "—" if x is None else f"{x:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--quick", action="store_true", help="fewer cases, shorter runs")
    args = parser.parse_args()
    table = statics(args.quick)
    cols = list(next(iter(table.values())))
    print("statics: sag below the plate tops, mm")
    print(f"{'case':34}" + "".join(f"{c:>20}" for c in cols))
    for name, row in table.items():
        print(f"{name:34}" + "".join(f"{_fmt(row[c]):>20}" for c in cols))
    sens = {} if args.quick else sensitivity()
    if sens:
        print("\nsensitivity of the sheet's 2×2 statics, mm")
        for name, row in sens.items():
            print(f"  {name:36}" + "".join(f"{k}: {x:5.1f}  " for k, x in row.items()))
    measured, expected = v.rolling_acceleration("sheet")
    print(
        f"\nfree sphere on a plate tilted 0.2 rad: {measured:.1f} mm/s², 5/7·g·sin θ {expected:.1f}"
    )
    rest = drop(args.quick)
    print("sphere dropped 10 mm onto the strip: at rest (|dz/dt| < 1 mm/s) after, s:")
    for k, t in rest.items():
        print(f"  {k}: {t:.3f}")
    seconds = 0.3 if args.quick else 1.0
    runs = []
    for size in (2, 4):
        for with_object in (False, True):
            for backend in ("25d", "sheet"):
                runs.append(speed(backend, size, with_object, seconds))
    print(f"\nspeed (x real time, wall / cpu; compiled kernel: {COMPILED})")
    for r in runs:
        obj = "1 puck" if r["object"] else "no object"
        print(
            f"  {r['backend']:6} {r['array']:4} {obj:10} "
            f"{r['realtime_wall']:7.2f} / {r['realtime_cpu']:7.2f}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "statics_mm": table,
        "sensitivity_mm": sens,
        "rolling_mm_s2": {"measured": measured, "expected": expected},
        "drop_rest_s": rest,
        "speed": runs,
        "compiled": COMPILED,
    }
    (args.out / "physics_sheet.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
