"""Speed of the 2.5D surface physics: simulated seconds per wall second.

Runs one object on 2×2 and 8×8 arrays at a 1 kHz physics step, with the plate
poses held, updated at 100 Hz and updated every step (1 kHz, the worst case:
the surface is rebuilt each tick), while the tiles tilt in a slow rotating
pattern so the object keeps moving. Prints the real-time factors and, as a
machine-independent figure, each case's cost relative to the 2×2 held-pose case
measured in the same run; writes ``physics.json`` to ``--out``. Both wall-clock
and process-CPU factors are printed: on a shared machine the CPU figure is the
steadier one.

    python bench/physics.py [--out out/bench] [--seconds 2.0]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from sim.physics import Surface25D
from tilenet.geometry import ArrayGeometry

DT = 1e-3


def _poses(array: ArrayGeometry, t: float) -> np.ndarray:
    poses = np.empty((array.rows, array.cols, 3))
    rows, cols = np.meshgrid(np.arange(array.rows), np.arange(array.cols), indexing="ij")
    poses[..., 0] = (0.8 * t + 0.5 * (rows + cols)) % (2 * math.pi)
    poses[..., 1] = 0.06 + 0.03 * np.sin(1.3 * t + rows)
    poses[..., 2] = 90.0 + 5.0 * np.sin(0.7 * t + cols)
    return poses


def run_case(size: int, kind: str, update_every: int | None, seconds: float) -> dict[str, object]:
    array = ArrayGeometry(rows=size, cols=size)
    sim = Surface25D(array, poses=_poses(array, 0.0))
    x, y = array.tile_centre(size // 2, size // 2)
    sim.place_object(kind, x - 60.0, y + 20.0)
    steps = round(seconds / DT)
    # Poses made before the clock starts: only the physics is timed.
    schedule = {
        k: _poses(array, k * DT)
        for k in range(0, steps, update_every if update_every is not None else steps)
    }
    start, cpu_start = time.perf_counter(), time.process_time()
    for k in range(steps):
        if update_every is not None and k % update_every == 0:
            sim.set_plate_poses(schedule[k])
        sim.step(DT)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    state = sim.object_state()
    return {
        "array": f"{size}x{size}",
        "object": kind,
        "pose_update_hz": None if update_every is None else 1.0 / (DT * update_every),
        "physics_hz": 1.0 / DT,
        "simulated_s": seconds,
        "wall_s": wall,
        "cpu_s": cpu,
        "realtime_factor": seconds / wall,
        "realtime_factor_cpu": seconds / cpu,
        "us_per_step": wall / steps * 1e6,
        "object_travel_mm": float(np.linalg.norm(state.position[:2] - (x - 60.0, y + 20.0))),
        "on_array": state.on_array,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per case")
    args = parser.parse_args()
    cases = []
    for size in (2, 8):
        for kind in ("sphere", "puck"):
            for every in (None, 10, 1):
                cases.append(run_case(size, kind, every, args.seconds))
    base = next(c for c in cases if c["array"] == "2x2" and c["pose_update_hz"] is None)
    base_us = float(base["us_per_step"])  # type: ignore[arg-type]
    print(
        f"{'array':6} {'object':7} {'poses':>8} {'x real (wall)':>13} {'x real (cpu)':>12} "
        f"{'us/step':>8} {'cost/base':>9}"
    )
    for c in cases:
        hz = "held" if c["pose_update_hz"] is None else f"{c['pose_update_hz']:.0f} Hz"
        c["cost_vs_base"] = float(c["us_per_step"]) / base_us  # type: ignore[arg-type]
        print(
            f"{c['array']:6} {c['object']:7} {hz:>8} {c['realtime_factor']:13.1f} "
            f"{c['realtime_factor_cpu']:12.1f} "
            f"{c['us_per_step']:8.1f} {c['cost_vs_base']:9.2f}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "physics.json").write_text(json.dumps({"cases": cases}, indent=2))


if __name__ == "__main__":
    main()
