"""Speed of the MuJoCo surface backend against the 2.5D model, on a 2×2 array.

One puck, 1 ms interface steps (MuJoCo steps at 2 ms), plate poses updated at
100 Hz in a slow rotating tilt pattern so the object keeps moving. Prints
simulated seconds per wall second (× real time) for both backends, measured in
the same run, and MuJoCo's cost as a multiple of the 2.5D model's; also the
one-off build-and-settle time. Writes ``physics_mujoco.json`` to ``--out``.
Without the ``[mujoco]`` extra it says so and exits 0.

    python bench/physics_mujoco.py [--out out/bench] [--seconds 2.0]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from sim.physics.backends import backend_available, make_physics
from tilenet.geometry import ArrayGeometry

DT = 1e-3
POSE_EVERY = 10  # steps: 100 Hz


def _poses(array: ArrayGeometry, t: float) -> np.ndarray:
    poses = np.empty((array.rows, array.cols, 3))
    rows, cols = np.meshgrid(np.arange(array.rows), np.arange(array.cols), indexing="ij")
    poses[..., 0] = (0.8 * t + 0.5 * (rows + cols)) % (2 * math.pi)
    poses[..., 1] = 0.06 + 0.03 * np.sin(1.3 * t + rows)
    poses[..., 2] = 90.0 + 5.0 * np.sin(0.7 * t + cols)
    return poses


def run_case(name: str, seconds: float) -> dict[str, object]:
    array = ArrayGeometry()
    t0 = time.perf_counter()
    sim = make_physics(name, array, poses=_poses(array, 0.0))
    build = time.perf_counter() - t0
    sim.place_object("puck", -130.5, -130.5)
    steps = round(seconds / DT)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        if k % POSE_EVERY == 0:
            sim.set_plate_poses(_poses(array, k * DT))
        sim.step(DT)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    state = sim.object_state()
    return {
        "backend": name,
        "array": "2x2",
        "simulated_s": seconds,
        "build_s": build,
        "realtime_wall": seconds / wall,
        "realtime_cpu": seconds / cpu,
        "final_position_mm": [float(v) for v in state.position],
        "on_array": state.on_array,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    if not backend_available("mujoco"):
        print("physics_mujoco: skipped (install the [mujoco] extra to run it)")
        return
    base = run_case("25d", args.seconds)
    mj = run_case("mujoco", args.seconds)
    ratio = float(base["realtime_cpu"]) / float(mj["realtime_cpu"])  # type: ignore[arg-type]
    for case in (base, mj):
        print(
            f"{case['backend']:>6} 2x2 puck: {case['realtime_wall']:.2f}x real time (wall), "
            f"{case['realtime_cpu']:.2f}x (cpu); build {case['build_s']:.2f} s"
        )
    print(f"mujoco costs {ratio:.1f}x the 2.5D model per simulated second (cpu)")
    args.out.mkdir(parents=True, exist_ok=True)
    record = {"cases": [base, mj], "mujoco_cost_vs_25d": ratio}
    (args.out / "physics_mujoco.json").write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
