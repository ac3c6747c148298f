"""The material check on a whole command set, and what to do about violations.

Before a command set is sent, the poses the array will take are checked with
:func:`tilenet.workspace.check_material` — the same α ≤ L·(1 + m),
β ≤ √2·L·(1 + m) rule, with the same strain margin m, that every tile applies
to its own pose against its neighbours'. The poses checked are *predicted*:

* a MOVE (or VIBRATE) tile takes its commanded pose, or — when the set asks for
  saturation — the pose the tile will saturate it to
  (:func:`tilenet.kinematics.saturate_pose` in the tile's frame: same δ and r,
  φ cut to the workspace boundary), so a table entry the tile cannot reach is
  not judged as if it could;
* a HOLD tile stays where it is (``current``, the poses last reported).

A VIBRATE tile is checked at the pose it oscillates about; the ±amplitude on r
is not checked (the tiles do not check it either).

Policies (:data:`~tilenet.control.config.MaterialPolicy`): ``warn`` passes the
set unchanged with its violations; ``saturate`` blends the offending movable
tiles' φ and r toward the neutral pose (0, 0, 90) by the largest common factor
that clears every violation (bisection; the all-neutral array always passes),
widening the set of tiles when clearing one pair strains another; ``refuse``
returns no set. Pure functions: the coordinator logs and acts on the result.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.control.commands import CommandKind, CommandSet
from tilenet.control.config import MaterialPolicy
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import joint_angles_from_pose, saturate_pose
from tilenet.workspace import MaterialViolation, check_material

__all__ = [
    "MaterialDecision",
    "apply_material_policy",
    "material_violations",
    "predicted_poses",
]

FloatArray = npt.NDArray[np.float64]
Action = Literal["ok", "warned", "saturated", "refused"]

_BISECT_STEPS = 12


@dataclass(frozen=True, slots=True)
class MaterialDecision:
    """The outcome of :func:`apply_material_policy`.

    ``commands`` is the set to send (None when refused); ``violations`` those of
    the predicted poses as commanded; ``remaining`` those left in the set sent
    (empty unless warned); ``adjusted`` the tiles whose pose saturation changed;
    ``scale`` the blend factor toward neutral used for them (1 = unchanged);
    ``predicted`` the (rows, cols, 3) poses checked, array frame.
    """

    action: Action
    commands: CommandSet | None
    violations: tuple[MaterialViolation, ...]
    remaining: tuple[MaterialViolation, ...]
    adjusted: tuple[TileIndex, ...]
    scale: float
    predicted: FloatArray


def predicted_poses(
    commands: CommandSet, current: npt.ArrayLike, geometry: ArrayGeometry
) -> FloatArray:
    """The (rows, cols, 3) poses the array takes under ``commands``.

    ``current`` (rows, cols, 3): each tile's pose now (δ rad array frame, φ rad,
    r mm), used for HOLD tiles. Tiles whose commanded pose is out of reach are
    predicted at their saturated pose when ``commands.saturate``; otherwise at
    the commanded pose (the tile will refuse it: that is not a material matter).
    """
    cur = np.asarray(current, dtype=np.float64)
    if cur.shape != commands.poses.shape:
        raise ValueError(f"current poses must have shape {commands.poses.shape}, got {cur.shape}")
    out = np.where((commands.kinds == CommandKind.HOLD)[..., None], cur, commands.poses)
    if not commands.saturate:
        return out
    tilted = (commands.kinds != CommandKind.HOLD) & (out[..., 1] > 0)
    idx = np.argwhere(tilted)
    if len(idx) == 0:
        return out
    rows, cols = idx[:, 0], idx[:, 1]
    yaws = np.array([geometry.yaw(int(r), int(c)) for r, c in idx])
    p = out[rows, cols]
    d_tile = (p[:, 0] - yaws) % (2 * np.pi)
    # IK is cheap; the boundary search is not, so only unreachable poses get it
    # (and those are the few table entries, cached).
    ok = np.asarray(joint_angles_from_pose(d_tile, p[:, 1], p[:, 2], geometry.tile).ok)
    for k in np.flatnonzero(~ok):
        phi = _saturated_phi(float(d_tile[k]), float(p[k, 1]), float(p[k, 2]), geometry.tile)
        # Where even flat is out of reach the tile refuses; keep the request for the check.
        if phi is not None:
            out[rows[k], cols[k], 1] = phi
    return out


@functools.lru_cache(maxsize=4096)
def _saturated_phi(d_tile: float, phi: float, r: float, tile: TileGeometry) -> float | None:
    """φ (rad) a tile saturates (δ_tile, φ, r) to, or None if not even flat is reachable."""
    sat = saturate_pose(d_tile, phi, r, tile)
    return float(sat.phi) if bool(sat.ok) else None


def _is_neutral(poses: FloatArray) -> npt.NDArray[np.bool_]:
    flat: npt.NDArray[np.bool_] = (np.abs(poses[..., 1]) <= 1e-12) & (
        np.abs(poses[..., 2] - NEUTRAL_POSE[2]) <= 1e-9
    )
    return flat


@functools.lru_cache(maxsize=64)
def _neutral_passes(geometry: ArrayGeometry) -> bool:
    """Whether neutral neighbours satisfy the material rule on this geometry."""
    block = geometry.model_copy(update={"rows": 2, "cols": 2, "mounting_yaw": None})
    return not check_material(np.tile(np.asarray(NEUTRAL_POSE), (2, 2, 1)), block)


@functools.lru_cache(maxsize=256)
def _sub_geometry(geometry: ArrayGeometry, r0: int, c0: int, h: int, w: int) -> ArrayGeometry:
    yaws = geometry.mounting_yaw
    sub = None if yaws is None else tuple(tuple(row[c0 : c0 + w]) for row in yaws[r0 : r0 + h])
    return geometry.model_copy(update={"rows": h, "cols": w, "mounting_yaw": sub})


def material_violations(poses: FloatArray, geometry: ArrayGeometry) -> list[MaterialViolation]:
    """:func:`~tilenet.workspace.check_material` on the part of the array that can violate.

    Two neutral neighbours never overstretch the material (checked once per
    geometry), so only the bounding box of the non-neutral tiles, grown by one
    tile, is checked; the violations are reported in whole-array coordinates.
    """
    active = ~_is_neutral(poses)
    if not active.any():
        return []
    rows, cols = geometry.rows, geometry.cols
    if not _neutral_passes(geometry):
        return check_material(poses, geometry)
    rs, cs = np.nonzero(active)
    r0, r1 = max(0, int(rs.min()) - 1), min(rows, int(rs.max()) + 2)
    c0, c1 = max(0, int(cs.min()) - 1), min(cols, int(cs.max()) + 2)
    if (r1 - r0, c1 - c0) == (rows, cols):
        return check_material(poses, geometry)
    sub = _sub_geometry(geometry, r0, c0, r1 - r0, c1 - c0)
    found = check_material(poses[r0:r1, c0:c1], sub)
    return [
        dataclasses.replace(
            v,
            tile_a=(v.tile_a[0] + r0, v.tile_a[1] + c0),
            tile_b=(v.tile_b[0] + r0, v.tile_b[1] + c0),
        )
        for v in found
    ]


def _blend(poses: FloatArray, tiles: list[TileIndex], base: FloatArray, s: float) -> FloatArray:
    out = poses.copy()
    neutral = np.asarray(NEUTRAL_POSE)
    for r, c in tiles:
        p = base[r, c]
        out[r, c, 1] = s * p[1]
        out[r, c, 2] = neutral[2] + s * (p[2] - neutral[2])
    return out


def apply_material_policy(
    commands: CommandSet,
    current: npt.ArrayLike,
    geometry: ArrayGeometry,
    policy: MaterialPolicy,
) -> MaterialDecision:
    """Check ``commands`` against the material constraint and apply ``policy``.

    ``current`` (rows, cols, 3) is each tile's pose now (array frame), used for
    held tiles; ``geometry`` carries L, D and the strain margin the tiles enforce.
    """
    predicted = predicted_poses(commands, current, geometry)
    violations = tuple(material_violations(predicted, geometry))
    if not violations:
        return MaterialDecision("ok", commands, (), (), (), 1.0, predicted)
    if policy == "warn":
        return MaterialDecision("warned", commands, violations, violations, (), 1.0, predicted)
    if policy == "refuse":
        return MaterialDecision("refused", None, violations, violations, (), 1.0, predicted)
    movable = commands.kinds != CommandKind.HOLD
    involved: list[TileIndex] = []
    found = list(violations)
    while True:
        new = [t for v in found for t in (v.tile_a, v.tile_b) if movable[t] and t not in involved]
        if not new and found:
            # Only held tiles are left straining the material: nothing to adjust.
            return MaterialDecision(
                "refused", None, violations, tuple(found), tuple(involved), 0.0, predicted
            )
        involved.extend(dict.fromkeys(new))
        found = material_violations(_blend(predicted, involved, predicted, 0.0), geometry)
        if not found:
            break
    lo, hi = 0.0, 1.0  # lo passes, hi fails
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if material_violations(_blend(predicted, involved, predicted, mid), geometry):
            hi = mid
        else:
            lo = mid
    final = _blend(predicted, involved, predicted, lo)
    adjusted = tuple(sorted(involved))
    label = f"{commands.label} (material-saturated ×{lo:.3f})"
    return MaterialDecision(
        "saturated", commands.with_poses(final, label=label), violations, (), adjusted, lo, final
    )
