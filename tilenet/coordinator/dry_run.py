"""Plan and validate a run without moving anything (``tilenet run --dry-run``).

:func:`validate_route` is pure: for the planned path from a start point to the
controller's target it takes every transition's table poses, predicts what the
tiles will take (saturation of out-of-reach φ when the config asks for it),
and checks reachability and the material constraint with the margin the tiles
enforce, reporting what the configured policy would do. It also checks that
the centring tilt (``centring.phi_max_rad`` at ``centring.r_mm``) is reachable
in every direction.

:func:`dry_run` adds the array: enumerate and discover it (no motion, no
heartbeats, so no watchdog is armed), read the strain margin the tiles use,
find the start from the tracker (or take it as given), and validate.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey
from tilenet.aliases import NEUTRAL_POSE, Pose, TileIndex
from tilenet.control.commands import CommandSet
from tilenet.control.material_policy import apply_material_policy, predicted_poses
from tilenet.control.state_machine import Controller, TargetError
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient, ArrayTopology
from tilenet.host import requests as rq
from tilenet.kinematics import joint_angles_from_pose, phi_max, saturate_pose
from tilenet.planning import NoPathError, Plan
from tilenet.regions import RegionId
from tilenet.tracking.base import ObjectTracker, TrackSample

__all__ = ["DryRunReport", "PlanReport", "TransitionCheck", "dry_run", "validate_route"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TransitionCheck:
    """One planned move ``current → next``: requested and predicted poses, problems.

    Poses are (δ rad array frame, φ rad, r mm) for the tiles off the neutral pose.
    ``saturated`` tiles will have φ cut by the tile; ``unreachable`` tiles will
    refuse; ``violations`` are the material violations of the predicted poses
    and ``action`` what the material policy does about them.
    """

    current: RegionId
    next: RegionId
    requested: dict[TileIndex, Pose]
    predicted: dict[TileIndex, Pose]
    saturated: tuple[TileIndex, ...]
    unreachable: tuple[TileIndex, ...]
    violations: tuple[str, ...]
    action: str
    scale: float

    def problems(self, *, saturate: bool) -> list[str]:
        """What the tiles would refuse (``saturate``: whether the config asks them to)."""
        a, b = self.current, self.next
        out = [
            f"{a}→{b}: tile {t} pose {list(self.requested[t])} is out of reach"
            + ("" if saturate else " (saturate is off: the tile will refuse it)")
            for t in self.unreachable
        ]
        if self.action == "refused":
            out.append(f"{a}→{b}: material policy refuses: " + "; ".join(self.violations))
        elif self.action == "warned":
            out.append(
                f"{a}→{b}: material violations sent as they are (the tiles will refuse "
                "with STRAIN_LIMIT): " + "; ".join(self.violations)
            )
        return out

    def notes(self) -> list[str]:
        """What the tiles will change but take (saturation)."""
        a, b = self.current, self.next
        out: list[str] = []
        if self.action == "saturated":
            out.append(f"{a}→{b}: material-saturated ×{self.scale:.3f}: " + self.violations[0])
        if self.saturated:
            out.append(f"{a}→{b}: tiles {list(self.saturated)} will saturate φ")
        return out

    def to_dict(self) -> dict[str, Any]:
        def poses(d: dict[TileIndex, Pose]) -> list[dict[str, Any]]:
            return [
                {"tile": list(t), "delta_rad": p[0], "phi_rad": p[1], "r_mm": p[2]}
                for t, p in sorted(d.items())
            ]

        return {
            "current": str(self.current),
            "next": str(self.next),
            "requested": poses(self.requested),
            "predicted": poses(self.predicted),
            "saturated": [list(t) for t in self.saturated],
            "unreachable": [list(t) for t in self.unreachable],
            "violations": list(self.violations),
            "material_action": self.action,
            "material_scale": self.scale,
        }


@dataclass(frozen=True, slots=True)
class PlanReport:
    """The validated plan from ``start`` to ``target`` (mm, array frame)."""

    start: tuple[float, float]
    target: tuple[float, float]
    start_region: RegionId | None
    target_region: RegionId
    plan: Plan | None
    transitions: tuple[TransitionCheck, ...]
    problems: tuple[str, ...]
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "start": list(self.start),
            "target": list(self.target),
            "start_region": None if self.start_region is None else str(self.start_region),
            "target_region": str(self.target_region),
            "path": [] if self.plan is None else [str(r) for r in self.plan.path],
            "cost_mm": None if self.plan is None else self.plan.cost,
            "transitions": [t.to_dict() for t in self.transitions],
            "problems": list(self.problems),
            "notes": list(self.notes),
        }


def _off_neutral(poses: FloatArray) -> dict[TileIndex, Pose]:
    out: dict[TileIndex, Pose] = {}
    for r in range(poses.shape[0]):
        for c in range(poses.shape[1]):
            d, p, rr = (float(v) for v in poses[r, c])
            if p > 0 or abs(rr - NEUTRAL_POSE[2]) > 1e-9:
                out[(r, c)] = (d, p, rr)
    return out


def validate_route(
    controller: Controller, start: tuple[float, float], geometry: ArrayGeometry
) -> PlanReport:
    """Plan from ``start`` (x, y mm) to the controller's target and check every move.

    Uses the controller's planner (its blocked regions), pose map and config
    (saturate flag, material policy). Pure: nothing is sent.
    """
    part = controller.partition
    start_region = part.region_at(*start)
    target = controller.target
    if start_region is None:
        problem = str(TargetError(start, part.outline)).replace("target", "start", 1)
        return PlanReport(start, target, None, controller.target_region, None, (), (problem,))
    try:
        plan = controller.planner.plan(start_region, controller.target_region)
    except NoPathError as exc:
        return PlanReport(
            start, target, start_region, controller.target_region, None, (), (str(exc),)
        )
    neutral = np.empty((*controller.shape, 3))
    neutral[...] = NEUTRAL_POSE
    problems: list[str] = []
    notes: list[str] = []
    checks: list[TransitionCheck] = []
    for a, b in zip(plan.path, plan.path[1:], strict=False):
        check = _check_transition(controller, geometry, neutral, a, b)
        checks.append(check)
        problems.extend(check.problems(saturate=controller.config.saturate))
        notes.extend(check.notes())
    note = _centring_note(controller, geometry)
    if note is not None:
        notes.append(note)
    return PlanReport(
        start,
        target,
        start_region,
        controller.target_region,
        plan,
        tuple(checks),
        tuple(problems),
        tuple(notes),
    )


def _check_transition(
    controller: Controller, geometry: ArrayGeometry, neutral: FloatArray, a: RegionId, b: RegionId
) -> TransitionCheck:
    """Reachability and the material decision of the move ``a → b`` from neutral poses."""
    cfg = controller.config
    poses = controller.pose_map.poses(a, b).as_array()
    cmds = CommandSet.move(poses, saturate=cfg.saturate, label=f"{a}→{b}")
    saturated: list[TileIndex] = []
    unreachable: list[TileIndex] = []
    for (r, c), p in _off_neutral(poses).items():
        d_tile = (p[0] - geometry.yaw(r, c)) % (2 * math.pi)
        if bool(joint_angles_from_pose(d_tile, p[1], p[2], geometry.tile).ok):
            continue
        sat = saturate_pose(d_tile, p[1], p[2], geometry.tile)
        (saturated if cfg.saturate and bool(sat.ok) else unreachable).append((r, c))
    decision = apply_material_policy(cmds, neutral, geometry, cfg.material_policy)
    predicted = (
        predicted_poses(cmds, neutral, geometry)
        if decision.commands is None
        else decision.predicted
    )
    return TransitionCheck(
        a,
        b,
        _off_neutral(poses),
        _off_neutral(predicted),
        tuple(saturated),
        tuple(unreachable),
        tuple(str(v) for v in decision.violations),
        decision.action,
        decision.scale,
    )


def _centring_note(controller: Controller, geometry: ArrayGeometry) -> str | None:
    """A note if the centring tilt is out of reach in some direction (it will saturate)."""
    g = controller.config.centring
    deltas = np.linspace(0, 2 * math.pi, 72, endpoint=False)
    reach = float(np.nanmin(phi_max(np.full_like(deltas, g.r_mm), deltas, geometry.tile)))
    if g.phi_max_rad <= reach:
        return None
    return (
        f"centring tilt {g.phi_max_rad:.3f} rad at r = {g.r_mm} mm exceeds the "
        f"workspace in some directions (min reachable {reach:.3f} rad); it will saturate"
    )


@dataclass(frozen=True, slots=True)
class DryRunReport:
    """What ``tilenet run --dry-run`` found: the array, the start and the plan."""

    topology: dict[str, Any]
    strain_margin: float
    start_source: str
    plan: PlanReport
    problems: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.problems and self.plan.ok

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "topology": self.topology,
            "strain_margin": self.strain_margin,
            "start_source": self.start_source,
            "plan": self.plan.to_dict(),
            "problems": list(self.problems),
        }


async def first_sample(tracker: ObjectTracker, deadline_s: float) -> TrackSample:
    """The first valid sample from ``tracker``; raises TimeoutError after ``deadline_s``."""
    latest = tracker.latest_valid()
    if latest is not None:
        return latest
    async with asyncio.timeout(deadline_s):
        while True:
            sample = await tracker.sample()
            if sample.valid:
                return sample


async def dry_run(
    client: ArrayClient,
    controller: Controller,
    geometry: ArrayGeometry,
    *,
    start: tuple[float, float] | None = None,
    tracker: ObjectTracker | None = None,
    enumerate_array: bool = True,
) -> DryRunReport:
    """Enumerate (unless ``enumerate_array`` is False: a caller that has just done
    so) and discover the array, then validate the plan; moves nothing.

    The strain margin planned with is the root tile's; every tile that answered
    is asked for its own (one cycle), and one that enforces another margin is a
    problem. The start is ``start`` when given, else the tracker's first valid
    sample (within ``runtime.first_sample_s``). Raises SessionError if the USB
    tile does not answer, TimeoutError if the tracker stays silent.
    """
    rt = controller.config.runtime
    if enumerate_array:
        await client.enumerate(settle_s=rt.enumerate_settle_s)
    topo = await client.discover()
    expected = controller.shape
    problems = _topology_problems(topo, expected)
    yaws = {
        rc: rec.yaw_turns
        for rc, rec in topo.tiles.items()
        if rc[0] < expected[0] and rc[1] < expected[1]
    }
    geom = geometry.with_yaws(yaws) if yaws else geometry
    margin, margin_problems = await _strain_margins(client, list(topo.tiles), geom.strain_margin)
    problems.extend(margin_problems)
    geom = geom.model_copy(update={"strain_margin": margin})
    missing = [rc for rc in topo.missing if rc[0] < expected[0] and rc[1] < expected[1]]
    if missing:
        controller.set_faults(missing, now=0.0)
    if start is not None:
        source = "given"
    elif tracker is not None:
        sample = await first_sample(tracker, rt.first_sample_s)
        start = sample.xy
        source = f"tracker {tracker.name}"
    else:
        raise ValueError("dry_run needs a start point or a tracker")
    plan = validate_route(controller, start, geom)
    return DryRunReport(topo.to_dict(), margin, source, plan, tuple(problems))


def _topology_problems(topo: ArrayTopology, expected: tuple[int, int]) -> list[str]:
    """Missing tiles, a grid of another size, miswired links, other protocol versions."""
    problems: list[str] = []
    if topo.missing:
        problems.append(f"tiles did not answer: {sorted(topo.missing)}")
    if tuple(topo.grid) != expected:
        problems.append(
            f"array is {topo.grid[0]}×{topo.grid[1]}, expected {expected[0]}×{expected[1]}"
        )
    for rc, rec in topo.miswired:
        problems.append(f"tile {rc} port {rec.port.name} miswired: {rec.reason}")
    for rc, tile in topo.tiles.items():
        if not tile.version_ok:
            problems.append(f"tile {rc} speaks another protocol version or catalogue")
    return problems


async def _strain_margins(
    client: ArrayClient, tiles: list[TileIndex], host_margin: float
) -> tuple[float, list[str]]:
    """(the root's strain margin, problems): every tile's margin read in one cycle.

    ``host_margin`` stands when the root's cannot be read.
    """
    root = client.root
    asked = [root, *(t for t in tiles if t != root)]
    outcomes = await client.cycle(rq.get_config(t, ConfigKey.STRAIN_MARGIN) for t in asked)
    got = outcomes[root]
    if not isinstance(got, m.ConfigValue):
        return host_margin, [f"could not read the tiles' strain margin: {got}"]
    margin = float(got.value)
    problems: list[str] = []
    for t, outcome in outcomes.items():
        if not isinstance(outcome, m.ConfigValue):
            problems.append(f"could not read tile {t}'s strain margin: {outcome}")
        elif abs(outcome.value - margin) > 1e-6:
            problems.append(
                f"tile {t} enforces strain margin {outcome.value:.3f}, the root "
                f"{margin:.3f}: the plan is checked with the root's"
            )
    return margin, problems
