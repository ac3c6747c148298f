"""``tilenet workspace``: the paper's workspace figures and numbers.

Writes three PNG figures into ``--out`` (single-tile workspace from above, full
vs radially symmetric; α_max and β_max/√2 against D; largest φ and γ against L
for several r with the prototype's L marked) and a ``summary.json``; with
``--json`` the same numbers go to stdout. The two sweeps show their progress
(:mod:`apps.progress`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from apps.cli import UsageError, add_command
from apps.exit_codes import epilog
from apps.progress import progress_task
from apps.values import input_file, make_output_dir, number
from tilenet.frames import delta_array_to_tile
from tilenet.geometry import ArrayGeometry, ConfigError, load_array_geometry
from tilenet.kinematics import (
    IKFailure,
    joint_angles_from_pose,
    phi_max,
    phi_radially_symmetric,
    saturate_pose,
)
from tilenet.pose_table import Role, Transition, default_pose_table
from tilenet.workspace import (
    SharedWorkspace,
    TautOptimum,
    alpha_beta_max,
    check_material,
    flat_r_range,
    pulling_taut,
    radially_symmetric_poses,
    rs_peak,
    sweep_workspace,
    taut_optimum,
)

#: Largest pitch and material length the analysis takes, mm (10 m: far beyond any
#: array; above it the sweeps' grids lose meaning and, near 1e308, overflow).
MAX_LENGTH_MM = 10_000.0
ROLE_TILES: dict[Role, tuple[int, int]] = {
    Role.NW: (0, 0),
    Role.NE: (0, 1),
    Role.SW: (1, 0),
    Role.SE: (1, 1),
}
TAUT_RADII = (30.0, 50.0, 70.0, 90.0, 110.0)


DESCRIPTION = """\
The paper's workspace analysis for one tile geometry: three PNG figures in
--out (the single-tile workspace from above, full against radially symmetric;
α_max and β_max/√2 against the pitch D; the largest φ and γ against the
material length L for several r, the prototype's L marked) and summary.json;
--json prints the numbers on stdout. The sweeps show their progress on stderr.

Examples:
  tilenet workspace --out out/workspace
  tilenet workspace --spacing 300 --length 180 --grid coarse --json
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "workspace",
        help="workspace figures and numbers (α_max, β_max, L_min, pulling taut, pose table)",
        description=DESCRIPTION,
        epilog=epilog(ok="figures and summary.json written", uses=(0, 130)),
    )
    p.add_argument(
        "--out", type=Path, default=Path("out/workspace"), metavar="DIR", help="output folder"
    )
    p.add_argument("--json", action="store_true", help="print the numbers as JSON on stdout")
    p.add_argument("--plate-model", choices=("mirror", "paper"), help="plate orientation model")
    p.add_argument(
        "--spacing",
        type=number(0.0, MAX_LENGTH_MM, lo_open=True, unit="mm", what="a length"),
        metavar="MM",
        help="D: tile pitch, mm, more than the end-effector width (default 261)",
    )
    p.add_argument(
        "--length",
        type=number(0.0, MAX_LENGTH_MM, lo_open=True, unit="mm", what="a length"),
        metavar="MM",
        help="L: material length, mm (default 150)",
    )
    p.add_argument("--config", type=input_file, metavar="FILE", help="array geometry TOML file")
    p.add_argument(
        "--grid",
        choices=("coarse", "normal", "fine"),
        default="normal",
        help="sampling density of the sweeps (coarse is for quick checks)",
    )
    p.set_defaults(func=run)


_GRIDS: dict[str, dict[str, int]] = {
    "coarse": {"n_r": 12, "n_phi": 3, "n_delta": 12, "sweep": 30, "spacings": 8},
    "normal": {"n_r": 40, "n_phi": 6, "n_delta": 24, "sweep": 60, "spacings": 25},
    "fine": {"n_r": 80, "n_phi": 8, "n_delta": 48, "sweep": 90, "spacings": 40},
}


def _geometry(args: argparse.Namespace) -> ArrayGeometry:
    overrides: dict[str, Any] = {"spacing": args.spacing, "material_length": args.length}
    try:
        if args.config is not None:
            array = load_array_geometry(args.config, **overrides)
        else:
            array = ArrayGeometry.from_mapping(
                {k: v for k, v in overrides.items() if v is not None}, source="command line"
            )
        if args.plate_model is not None:
            tile = array.tile.model_dump() | {"plate_model": args.plate_model}
            array = ArrayGeometry.from_mapping(
                array.model_dump() | {"tile": tile}, source="command line"
            )
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if array.spacing > MAX_LENGTH_MM or array.material_length > MAX_LENGTH_MM:
        raise UsageError(f"D and L must be at most {MAX_LENGTH_MM:g} mm")
    return array


def _deg(x: float) -> float | None:
    return None if not math.isfinite(x) else round(math.degrees(x), 6)


def _table(array: ArrayGeometry) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """θ of every canonical pose (requested and saturated), and the material
    check of each transition's saturated poses.

    The table is read as the paper wrote it (φ = polar angle of O_E), whatever the
    shipped file's ``phi_meaning``: that is the reading whose 25° entries lie out
    of reach, which is what this report is for."""
    table = default_pose_table().with_phi_meaning("polar")
    tile = array.tile
    entries: list[dict[str, Any]] = []
    material: dict[str, Any] = {}
    # The table is written for a 2×2 block; other arrays are checked on a 2×2
    # of the same tiles and pitch, mounted at yaw 0.
    check_array = array
    if (array.rows, array.cols) != (2, 2):
        check_array = ArrayGeometry.from_mapping(
            array.model_dump() | {"rows": 2, "cols": 2, "mounting_yaw": None}
        )
    for transition in Transition:
        row_poses = np.zeros((2, 2, 3))
        for role in Role:
            rc = ROLE_TILES[role]
            delta, phi, r = table.polar_pose(transition, role, tile.plate_model)
            yaw = check_array.yaw(*rc)
            d_tile = float(delta_array_to_tile(delta, yaw))
            sol = joint_angles_from_pose(d_tile, phi, r, tile)
            sat = saturate_pose(d_tile, phi, r, tile)
            d_sat = float(np.mod(float(sat.delta) + yaw, 2 * math.pi))
            row_poses[rc] = (d_sat, float(sat.phi), float(sat.r))
            entries.append(
                {
                    "transition": transition.value,
                    "role": role.value,
                    "requested": {"delta_deg": _deg(delta), "phi_deg": _deg(phi), "r_mm": r},
                    "reachable": bool(sol.ok),
                    "reason": IKFailure(int(sol.reason)).name,
                    "theta_deg": [_deg(float(t)) for t in sol.theta] if sol.ok else None,
                    "theta_raw_deg": [_deg(float(t)) for t in sol.theta_raw],
                    "taken": {
                        "delta_deg": _deg(d_sat),
                        "phi_deg": _deg(float(sat.phi)),
                        "r_mm": float(sat.r),
                        "saturated": bool(sat.saturated),
                        "theta_deg": [_deg(float(t)) for t in sat.theta],
                    },
                }
            )
        if np.all(np.isfinite(row_poses)):
            violations = check_material(row_poses, check_array)
            material[transition.value] = [
                {
                    "tiles": [list(v.tile_a), list(v.tile_b)],
                    "kind": v.kind,
                    "value_mm": round(v.value, 3),
                    "limit_mm": round(v.limit, 3),
                    "strain": round(v.strain, 5),
                }
                for v in violations
            ]
        else:
            material[transition.value] = "unreachable pose in row"
    return entries, material


def _figures(
    out: Path,
    array: ArrayGeometry,
    sweep_pts: np.ndarray,
    in_rs: np.ndarray,
    spacings: np.ndarray,
    a_max: np.ndarray,
    b_max: np.ndarray,
    lengths: np.ndarray,
    taut_phi: np.ndarray,
    taut_gamma: np.ndarray,
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: list[str] = []
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.scatter(sweep_pts[~in_rs, 0], sweep_pts[~in_rs, 1], s=1, c="tab:red", label="full")
    ax.scatter(
        sweep_pts[in_rs, 0], sweep_pts[in_rs, 1], s=1, c="tab:blue", label="radially symmetric"
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm, tile frame)")
    ax.set_ylabel("y (mm, tile frame)")
    ax.set_title("Single-tile workspace (O_E seen from above)")
    ax.legend(loc="upper right", markerscale=8)
    paths.append(_save(fig, out / "workspace_top.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(spacings, a_max, label="α_max")
    ax.plot(spacings, b_max / math.sqrt(2), label="β_max/√2")
    ax.axvline(array.spacing, color="grey", lw=0.8, ls="--", label=f"D = {array.spacing:g} mm")
    ax.set_xlabel("D (mm)")
    ax.set_ylabel("minimum material length (mm)")
    ax.set_title(f"Shared workspace ({array.tile.plate_model} plate model)")
    ax.legend()
    paths.append(_save(fig, out / "alpha_beta_vs_spacing.png"))

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for j, r in enumerate(TAUT_RADII):
        ax1.plot(lengths, np.degrees(taut_phi[j]), label=f"r = {r:g} mm")
        ax2.plot(lengths, np.degrees(taut_gamma[j]), label=f"r = {r:g} mm")
    for ax, name in ((ax1, "(a) max reachable φ (deg)"), (ax2, "(b) max γ (deg)")):
        ax.axvline(array.material_length, color="grey", lw=1.5)
        ax.set_xlabel("L (mm)")
        ax.set_ylabel(name)
    ax1.legend()
    fig.suptitle(f"Pulling taut at D = {array.spacing:g} mm, δ directed away")
    paths.append(_save(fig, out / "taut_vs_length.png"))
    return paths


def _save(fig: Any, path: Path) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def run(args: argparse.Namespace) -> int:
    array = _geometry(args)
    tile = array.tile
    grid = _GRIDS[args.grid]
    make_output_dir(args.out, "--out")
    show = not args.json
    with progress_task("single-tile workspace", 1.0, enabled=show) as task:
        sweep = sweep_workspace(
            tile,
            n_delta=2 * grid["sweep"],
            n_phi=grid["sweep"],
            n_r=grid["sweep"],
            progress=task.update,
        )
    poses = radially_symmetric_poses(tile, grid["n_r"], grid["n_phi"], grid["n_delta"])
    low = tile.effector_width + 5.0
    spacings = np.unique(
        np.append(np.linspace(low, max(400.0, array.spacing), grid["spacings"]), array.spacing)
    )
    with progress_task("α_max, β_max against D", 1.0, enabled=show) as task:
        shared = alpha_beta_max(spacings, poses, tile, progress=task.update)
    lengths = np.linspace(100.0, 260.0, 161)
    curves = pulling_taut(array.spacing, lengths, TAUT_RADII, tile)
    optimum = taut_optimum(array.spacing, array.material_length, tile)
    entries, material = _table(array)

    at = int(np.flatnonzero(shared.spacing == array.spacing)[0])
    figures = _figures(
        args.out,
        array,
        sweep.points,
        sweep.in_rs,
        shared.spacing,
        shared.alpha_max,
        shared.beta_max,
        lengths,
        curves.phi,
        curves.gamma,
    )
    summary = _summary(array, args.grid, len(poses), shared, at, optimum, entries, material)
    summary["figures"] = figures
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, args.out)
    return 0


def _summary(
    array: ArrayGeometry,
    grid: str,
    n_poses: int,
    shared: SharedWorkspace,
    at: int,
    optimum: TautOptimum | None,
    entries: list[dict[str, Any]],
    material: dict[str, Any],
) -> dict[str, Any]:
    """The numbers of ``summary.json`` (figures added by the caller); angles in degrees.

    ``shared`` is :func:`~tilenet.workspace.alpha_beta_max`'s result, ``at`` the index
    of the array's own spacing in it, ``optimum`` :func:`~tilenet.workspace.taut_optimum`'s.
    """
    tile = array.tile
    phi_dirs = np.linspace(0.0, 2 * math.pi, 361)
    peak_r, peak_phi = rs_peak(tile)
    return {
        "geometry": {
            "spacing_mm": array.spacing,
            "material_length_mm": array.material_length,
            "strain_margin": array.strain_margin,
            "plate_model": tile.plate_model,
            "grid": grid,
            "poses_in_grid": n_poses,
        },
        "r_range_at_phi0_mm": list(flat_r_range(tile)),
        "phi_max_r90_deg": {
            "delta_0": _deg(float(phi_max(90.0, 0.0, tile))),
            "max_over_delta": _deg(float(np.nanmax(phi_max(90.0, phi_dirs, tile)))),
        },
        "phi_rs_r90_deg": _deg(float(phi_radially_symmetric(90.0, tile))),
        "phi_rs_peak": {"r_mm": peak_r, "phi_deg": _deg(peak_phi)},
        "alpha_max_mm": float(shared.alpha_max[at]),
        "beta_max_mm": float(shared.beta_max[at]),
        "beta_max_over_sqrt2_mm": float(shared.beta_max[at] / math.sqrt(2)),
        "l_min_mm": float(shared.l_min[at]),
        "decoupled": bool(array.material_length >= shared.l_min[at]),
        "pulling_taut_optimum": None
        if optimum is None
        else {
            "r_mm": optimum.r,
            "phi_deg": _deg(optimum.phi),
            "gamma_deg": _deg(optimum.gamma),
            "alpha_mm": optimum.alpha,
        },
        "canonical_table": entries,
        "canonical_table_material": material,
    }


def _print_summary(s: dict[str, Any], out: Path) -> None:
    g = s["geometry"]
    print(
        f"D = {g['spacing_mm']:g} mm, L = {g['material_length_mm']:g} mm, "
        f"{g['plate_model']} plate model"
    )
    lo, hi = s["r_range_at_phi0_mm"]
    print(f"r at φ = 0: {lo:.3f} … {hi:.3f} mm")
    print(
        f"φ_max(r = 90): {s['phi_max_r90_deg']['delta_0']:.3f}° at δ = 0, "
        f"{s['phi_max_r90_deg']['max_over_delta']:.3f}° max; φ_rs(90) = {s['phi_rs_r90_deg']:.3f}°"
    )
    print(
        f"α_max = {s['alpha_max_mm']:.2f} mm, β_max = {s['beta_max_mm']:.2f} mm, "
        f"L_min = {s['l_min_mm']:.2f} mm → L {'decouples' if s['decoupled'] else 'couples'} "
        "the tiles"
    )
    t = s["pulling_taut_optimum"]
    if t is not None:
        print(
            f"pulling taut: r = {t['r_mm']:.2f} mm, φ = {t['phi_deg']:.2f}°, "
            f"γ = {t['gamma_deg']:.2f}°"
        )
    n_sat = sum(1 for e in s["canonical_table"] if e["taken"]["saturated"])
    print(f"canonical table: {len(s['canonical_table'])} poses, {n_sat} saturated")
    print(f"wrote {', '.join(Path(f).name for f in s['figures'])} and summary.json to {out}")
