"""Workspace analysis: one tile's workspace, the material constraint between
tiles, the shared workspace of an array (α_max, β_max, L_min) and pulling taut.

All poses are (δ, φ, r) in rad and mm; see each module for its frame.
"""

from tilenet.workspace.material import (
    DIAGONAL_CORNERS,
    EDGE_CORNERS,
    MaterialViolation,
    alpha,
    beta,
    check_material,
    corner_offset,
    pair_violation,
)
from tilenet.workspace.shared import SharedWorkspace, alpha_beta_max, alpha_beta_max_naive
from tilenet.workspace.single import (
    WorkspaceSweep,
    flat_r_range,
    radially_symmetric_poses,
    rs_peak,
    sweep_workspace,
)
from tilenet.workspace.taut import TautCurves, TautOptimum, pulling_taut, taut_optimum

__all__ = [
    "DIAGONAL_CORNERS",
    "EDGE_CORNERS",
    "MaterialViolation",
    "SharedWorkspace",
    "TautCurves",
    "TautOptimum",
    "WorkspaceSweep",
    "alpha",
    "alpha_beta_max",
    "alpha_beta_max_naive",
    "beta",
    "check_material",
    "corner_offset",
    "flat_r_range",
    "pair_violation",
    "pulling_taut",
    "radially_symmetric_poses",
    "rs_peak",
    "sweep_workspace",
    "taut_optimum",
]
