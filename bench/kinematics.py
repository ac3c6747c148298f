"""Benchmark: vectorised IK vs a scalar ``math`` loop, and reduced vs naive L_min(D).

Both comparisons run in the same process, so the ratios are against a baseline
measured under the same conditions. Prints the figures and writes
``kinematics.json`` into ``--out`` (default ``out/bench``).

    python bench/kinematics.py [--out DIR] [--poses N] [--spacings K]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from tilenet.geometry import TileGeometry
from tilenet.kinematics import joint_angles_from_pose
from tilenet.workspace import alpha_beta_max, alpha_beta_max_naive, radially_symmetric_poses


def scalar_ik(delta: float, phi: float, r: float, tile: TileGeometry) -> tuple[float, ...] | None:
    """One pose with the math module: the same equation, leg by leg."""
    sp, b = math.sin(phi), math.cos(phi)
    half, radius = tile.half_leg, tile.base_radius
    out = []
    for az in tile.leg_azimuths:
        a = sp * math.cos(delta - az)
        rho = math.hypot(a, b)
        s = (0.5 * r - radius * a) / (half * rho)
        if not -1.0 <= s <= 1.0:
            return None
        theta = math.asin(s) - math.atan2(a, b)
        if not tile.theta_min <= theta <= tile.theta_max:
            return None
        out.append(theta)
    return tuple(out)


def best_of(repeats: int, fn: object) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--poses", type=int, default=1_000_000, help="vectorised batch size")
    parser.add_argument("--scalar-poses", type=int, default=100_000)
    parser.add_argument("--spacings", type=int, default=20)
    args = parser.parse_args()
    tile = TileGeometry()
    rng = np.random.default_rng(0)

    n = args.poses
    d = rng.uniform(0, 2 * math.pi, n)
    p = rng.uniform(0, 0.3, n)
    r = rng.uniform(10, 125, n)
    vec_s = best_of(5, lambda: joint_angles_from_pose(d, p, r, tile))
    m = args.scalar_poses
    pts = list(zip(d[:m].tolist(), p[:m].tolist(), r[:m].tolist(), strict=True))
    scalar_s = best_of(3, lambda: [scalar_ik(a, b, c, tile) for a, b, c in pts])
    # Same answers, or the timing means nothing.
    sol = joint_angles_from_pose(d[:m], p[:m], r[:m], tile)
    ref = np.array(
        [s if s is not None else (np.nan,) * 3 for s in (scalar_ik(*x, tile) for x in pts)]
    )
    agree = bool(np.allclose(sol.theta, ref, atol=1e-12, equal_nan=True))
    vec_rate, scalar_rate = n / vec_s, m / scalar_s

    spacings = np.linspace(160.0, 400.0, args.spacings)
    poses = radially_symmetric_poses(tile, n_r=16, n_phi=4, n_delta=16)
    red_s = best_of(3, lambda: alpha_beta_max(spacings, poses, tile))
    naive_s = best_of(1, lambda: alpha_beta_max_naive(spacings, poses, tile))
    reduced = alpha_beta_max(spacings, poses, tile)
    naive = alpha_beta_max_naive(spacings, poses, tile)
    same = bool(np.allclose(reduced.l_min, naive.l_min, rtol=1e-12))

    result = {
        "machine": {"python": platform.python_version(), "numpy": np.__version__},
        "ik": {
            "vectorised_poses": n,
            "vectorised_poses_per_s": vec_rate,
            "scalar_poses": m,
            "scalar_poses_per_s": scalar_rate,
            "ratio": vec_rate / scalar_rate,
            "target_poses_per_s": 2e6,
            "meets_target": vec_rate >= 2e6,
            "results_agree": agree,
        },
        "l_min": {
            "spacings": len(spacings),
            "poses_in_grid": len(poses),
            "reduced_s": red_s,
            "naive_s": naive_s,
            "ratio": naive_s / red_s,
            "results_agree": same,
            "l_min_at_261_mm": float(np.interp(261.0, spacings, reduced.l_min)),
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "kinematics.json").write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"IK vectorised {vec_rate / 1e6:.2f} M poses/s, scalar {scalar_rate / 1e3:.0f} k poses/s, "
        f"ratio {vec_rate / scalar_rate:.0f}× (agree: {agree})"
    )
    print(
        f"L_min for {len(spacings)} spacings, P = {len(poses)}: reduced {red_s:.3f} s, "
        f"naive {naive_s:.3f} s, ratio {naive_s / red_s:.1f}× (agree: {same})"
    )
    print(f"wrote {args.out / 'kinematics.json'}")


if __name__ == "__main__":
    main()
