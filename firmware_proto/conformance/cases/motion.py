"""Motion: set pose (reached in time), reject, saturate, joint limits, e-stop, stage + commit.

Poses are array frame (δ rad, φ rad, r mm). The test poses are well inside (or,
for the rejection cases, far outside) the workspace of the paper's tile
(legs 140 mm, θ ∈ [0, 7π/18]): at φ = 0 r reaches at most 131.6 mm, and at
r = 90 mm φ at most about 0.27 rad.
"""

from __future__ import annotations

import asyncio
import math

from firmware_proto import messages as m
from firmware_proto.codec import encode
from firmware_proto.conformance.case import CaseSkipped, case, require, require_close
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import (
    NEUTRAL,
    REST_TOL_RAD,
    Endpoint,
    at_rest,
    joint_error,
)
from firmware_proto.conformance.expect import expect_nack
from firmware_proto.conformance.profile import move_time_s
from firmware_proto.conformance.topology import manhattan
from firmware_proto.enums import Capability, ConfigKey, Fault, NackCode, TileMode
from firmware_proto.timing import min_commit_delay_us

#: A reachable tilted pose (δ, φ, r).
TARGET = (math.pi / 3, 0.2, 95.0)
#: A pose no tile of this design reaches: r beyond the fully stretched legs.
UNREACHABLE = (0.0, 0.0, 200.0)
#: Tilted far beyond the workspace at a reachable r: saturates to a smaller φ.
TOO_TILTED = (math.pi / 6, math.pi / 4, 90.0)
#: Joint tolerance of "reached": 2 encoder counts.
REACHED_TOL = REST_TOL_RAD
#: Pose tolerance of the reported (measured) pose against the command.
POSE_TOL_RAD = 0.01
POSE_TOL_MM = 1.0


def _angle_diff(a: float, b: float) -> float:
    return math.remainder(a - b, 2 * math.pi)


async def _limits(ep: Endpoint, tile: int) -> tuple[float, float]:
    return await ep.config(tile, ConfigKey.VEL_MAX), await ep.config(tile, ConfigKey.ACC_MAX)


def _pose_close(report: m.StateReport, pose: tuple[float, float, float]) -> bool:
    delta, phi, r = pose
    ok = abs(report.r - r) <= POSE_TOL_MM and abs(report.phi - phi) <= POSE_TOL_RAD
    return ok and (phi <= 0.05 or abs(_angle_diff(report.delta, delta)) <= POSE_TOL_RAD)


async def _reach(
    ep: Endpoint,
    tile: int,
    start: m.StateReport,
    started_at: float,
    rule: str,
    *,
    pose: tuple[float, float, float] | None = None,
    extra_s: float = 0.0,
) -> m.StateReport:
    """Wait for ``tile`` at rest at its joint target (and at ``pose``, if given) by
    profile time + 1 s (+ ``extra_s``) after ``started_at``; fail the case otherwise."""
    vel, acc = await _limits(ep, tile)
    target = (await ep.state(tile)).joint_target
    profile = move_time_s(start.joint_measured, target, vel, acc)
    deadline = started_at + profile + 1.0 + extra_s

    def done(s: m.StateReport) -> bool:
        return at_rest(s) and (pose is None or _pose_close(s, pose))

    report, ok = await ep.wait_state(tile, done, within_s=max(0.0, deadline - ep.loop_time))
    require(
        ok,
        rule,
        f"tile 0x{tile:04x} every θ within 2 counts of its target by profile "
        f"time {profile:.3f} s + 1 s" + ("" if pose is None else f" at pose {pose}"),
        expected=f"|θ − θ_target| ≤ {REACHED_TOL:.2e} rad, not moving",
        got=f"{joint_error(report):.2e} rad, moving={report.moving}, pose "
        f"({report.delta:.4f}, {report.phi:.4f}, {report.r:.3f}), target {report.joint_target}",
    )
    return report


@case(
    "motion.set_pose",
    clause=clause("motion.set_pose"),
    title="SetPose is reached: each θ within 2 encoder counts by profile time + 1 s",
    budget_s=20.0,
)
async def set_pose(ep: Endpoint) -> None:
    rule = clause("motion.set_pose")
    # The root, and on a multi-tile endpoint the farthest tile too (forwarded, and
    # perhaps mounted with another yaw: the pose is in the array frame either way).
    tiles = sorted({ep.root, ep.topology.farthest})
    starts = {tile: await ep.settle(tile) for tile in tiles}
    started: dict[int, float] = {}
    for tile in tiles:
        started[tile] = ep.loop_time
        taken = await ep.set_pose(tile, TARGET)
        require(not taken.saturated, rule, "PoseTaken.saturated", expected=False, got=True)
        require_close(taken.r, TARGET[2], 1e-3, rule, "PoseTaken.r", unit="mm")
        require_close(taken.phi, TARGET[1], 1e-5, rule, "PoseTaken.φ", unit="rad")
        require_close(_angle_diff(taken.delta, TARGET[0]), 0.0, 1e-5, rule, "PoseTaken.δ − δ_cmd")
    for tile in tiles:
        report = await _reach(
            ep, tile, starts[tile], started[tile], clause("motion.trajectory"), pose=TARGET
        )
        require(
            report.mode == TileMode.IDLE,
            rule,
            f"tile 0x{tile:04x} mode at rest after the move",
            expected="IDLE",
            got=report.mode.name,
        )


@case(
    "motion.unreachable",
    clause=clause("motion.unreachable"),
    title="a clearly unreachable pose is nacked UNREACHABLE_POSE and nothing moves",
)
async def unreachable(ep: Endpoint) -> None:
    rule = clause("motion.unreachable")
    tile = ep.root
    before = await ep.settle(tile)
    ep.touched(tile)
    await expect_nack(ep, tile, m.SetPose(*UNREACHABLE), NackCode.UNREACHABLE_POSE, rule)
    await ep.quiet()
    after = await ep.state(tile)
    require(
        after.joint_target == before.joint_target and not after.moving,
        rule,
        "joint targets after a refused pose",
        expected=before.joint_target,
        got=f"{after.joint_target}, moving={after.moving}",
    )


@case(
    "motion.saturate",
    clause=clause("motion.saturate"),
    title="saturation keeps δ and r, reduces φ ≤ requested, and reports the pose taken",
    budget_s=20.0,
)
async def saturate(ep: Endpoint) -> None:
    rule = clause("motion.saturate")
    tile = ep.root
    start = await ep.settle(tile)
    started_at = ep.loop_time
    taken = await ep.set_pose(tile, TOO_TILTED, saturate=True)
    delta, phi, r = TOO_TILTED
    require(taken.saturated, rule, "PoseTaken.saturated", expected=True, got=False)
    require_close(_angle_diff(taken.delta, delta), 0.0, 1e-5, rule, "PoseTaken.δ − δ_cmd")
    require_close(taken.r, r, 1e-3, rule, "PoseTaken.r", unit="mm")
    require(
        0.0 <= taken.phi < phi,
        rule,
        "PoseTaken.φ",
        expected=f"0 ≤ φ < {phi:.6g} rad",
        got=f"{taken.phi:.6g} rad",
    )
    await _reach(ep, tile, start, started_at, rule, pose=(taken.delta, taken.phi, taken.r))


@case(
    "motion.joint_limits",
    clause=clause("motion.joint_limits"),
    title="joint angles outside [θ_min, θ_max] are nacked JOINT_LIMIT and nothing moves",
    budget_s=20.0,
)
async def joint_limits(ep: Endpoint) -> None:
    rule = clause("motion.joint_limits")
    tile = ep.root
    lo = await ep.config(tile, ConfigKey.THETA_MIN)
    hi = await ep.config(tile, ConfigKey.THETA_MAX)
    before = await ep.settle(tile)
    ep.touched(tile)
    mid = (lo + hi) / 2
    for leg, theta in enumerate(
        ((hi + 0.05, mid, mid), (mid, lo - 0.05, mid), (mid, mid, hi + 0.5)), start=1
    ):
        nack = await expect_nack(ep, tile, m.SetJointAngles(theta), NackCode.JOINT_LIMIT, rule)
        require(
            nack.detail == leg, rule, "Nack.detail (the leg index)", expected=leg, got=nack.detail
        )
    await ep.quiet()
    after = await ep.state(tile)
    require(
        after.joint_target == before.joint_target and not after.moving,
        rule,
        "joint targets after refused joint angles",
        expected=before.joint_target,
        got=f"{after.joint_target}, moving={after.moving}",
    )
    # Inside the limits the same command is accepted (the tile does not refuse everything).
    inside = (before.joint_measured[0] + 0.02, *tuple(before.joint_measured[1:]))
    inside = tuple(min(max(t, lo), hi) for t in inside)
    started_at = ep.loop_time
    await ep.command(tile, m.SetJointAngles((inside[0], inside[1], inside[2])))
    report = await _reach(ep, tile, before, started_at, clause("motion.trajectory"))
    for i, (want, got) in enumerate(zip(inside, report.joint_target, strict=True)):
        require_close(got, want, 1e-5, rule, f"θ{i + 1} target after SetJointAngles", unit="rad")


@case(
    "states.emergency_stop",
    clause=clause("states.estop"),
    title="emergency stop halts a move and latches (motion nacked LATCHED) until Resume",
    budget_s=25.0,
)
async def emergency_stop(ep: Endpoint) -> None:
    rule = clause("states.estop")
    tile = ep.root
    await ep.settle(tile)
    await ep.set_pose(tile, TARGET)
    await asyncio.sleep(0.2)
    await ep.command(tile, m.EmergencyStop())
    vel, acc = await _limits(ep, tile)
    report, stopped = await ep.wait_state(tile, lambda s: not s.moving, within_s=vel / acc + 1.0)
    require(
        stopped,
        rule,
        "at rest after EmergencyStop within vel_max/acc_max + 1 s",
        expected="moving=False",
        got="still moving",
    )
    require(
        bool(report.faults & Fault.ESTOP_LATCHED),
        rule,
        "StateReport.faults",
        expected="ESTOP_LATCHED set",
        got=Fault(report.faults),
    )
    require(report.mode == TileMode.ESTOP, rule, "mode", expected="ESTOP", got=report.mode.name)
    await ep.quiet()
    held = await ep.state(tile)
    drift = max(abs(a - b) for a, b in zip(held.joint_target, report.joint_target, strict=True))
    require(
        drift == 0.0 and joint_error(held) <= REST_TOL_RAD and not held.moving,
        rule,
        "joints hold where they stopped",
        expected=f"targets unchanged, |θ − θ_target| ≤ {REST_TOL_RAD:.2e} rad",
        got=f"target drift {drift:.2e} rad, error {joint_error(held):.2e} rad",
    )
    await expect_nack(ep, tile, m.SetPose(*NEUTRAL), NackCode.LATCHED, rule)
    await ep.command(tile, m.Resume())
    cleared = await ep.state(tile)
    require(
        not cleared.faults & Fault.ESTOP_LATCHED,
        rule,
        "faults after Resume",
        expected="ESTOP_LATCHED clear",
        got=Fault(cleared.faults),
    )
    await ep.set_pose(tile, NEUTRAL)  # accepted again


@case(
    "stage_commit.broadcast",
    clause=clause("stage_commit"),
    title="staged poses wait; one broadcast Commit starts every tile, each reaches its pose",
    budget_s=40.0,
)
async def stage_commit(ep: Endpoint) -> None:
    rule = clause("stage_commit")
    tiles = ep.tiles
    if not all(ep.has_capability(t, Capability.STAGE_COMMIT) for t in tiles):
        raise CaseSkipped("a tile lacks Capability.STAGE_COMMIT")
    batch = 0x5C00 + (ep.session.next_seq() & 0xFF)
    starts: dict[int, m.StateReport] = {}
    for tile in tiles:
        starts[tile] = await ep.settle(tile)
        ep.touched(tile)
        reply = await ep.session.call(
            m.StagePose(*TARGET, batch=batch), dst=tile, expect=m.PoseTaken
        )
        require_close(reply.phi, TARGET[1], 1e-5, rule, "PoseTaken.φ of StagePose", unit="rad")
    await ep.quiet()
    for tile in tiles:
        s = await ep.state(tile)
        require(
            not s.moving and s.joint_target == starts[tile].joint_target,
            rule,
            f"tile 0x{tile:04x} before Commit (staged only)",
            expected="not moving, targets unchanged",
            got=f"moving={s.moving}, targets {s.joint_target}",
        )
    # Unicast Commit of a batch nobody staged is refused.
    await expect_nack(ep, ep.root, m.Commit(batch ^ 0x0100, 0), NackCode.NO_STAGED_MOVE, rule)
    hops = max(manhattan(ep.root, t) for t in tiles)
    commit = m.Commit(batch, 0)
    delay_us = int(min_commit_delay_us(hops, len(encode(ep.session.make(commit, dst=0)))) + 10_000)
    started_at = ep.loop_time
    await ep.session.broadcast(m.Commit(batch, delay_us))
    # Targets change when the move starts, start_delay after the Commit (plus a tick).
    await asyncio.sleep(delay_us * 1e-6 + 0.05)
    for tile in tiles:
        await _reach(ep, tile, starts[tile], started_at, rule, pose=TARGET, extra_s=delay_us * 1e-6)
