"""Motor faults (§8.6): a stalled leg or a failed encoder → safe hold, latched, with its Fault bit.

Runs only against tiles that report ``Capability.FAULT_INJECTION``: the faults
are made with the test-only InjectMotorFault request, which falsifies only what
the tile's fault detection sees (an encoder reading) or holds a leg's setpoint
(a stall) — an injection can make a leg hold still, never move it, so the case
is safe on a bench tile whose firmware was built with the hook; release
firmware does not advertise the bit and the case is skipped.

Each case runs on the root tile (the one the host reaches in one hop), injects
into one leg, and clears every injection in ``finally`` before the suite's
restore sends Resume.
"""

from __future__ import annotations

import math

from firmware_proto import messages as m
from firmware_proto.conformance.case import CaseSkipped, case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import NEUTRAL, Endpoint
from firmware_proto.conformance.expect import expect_nack
from firmware_proto.enums import Capability, ConfigKey, Fault, MotorFaultKind, NackCode, TileMode

#: The leg the faults are injected into (any leg would do; the last one is the
#: one a firmware that loops over "the first two" would miss).
LEG = 2
#: §8.6 bounds a conforming tile detects within: stall after ≤ 0.2 s beyond 0.1 rad.
STALL_ERROR_RAD = 0.1
STALL_TIME_S = 0.2


def _fault_tile(ep: Endpoint) -> int:
    tile = ep.root
    if not ep.has_capability(tile, Capability.FAULT_INJECTION):
        raise CaseSkipped("the root tile lacks Capability.FAULT_INJECTION")
    return tile


async def _clear(ep: Endpoint, tile: int) -> None:
    for leg in range(3):
        await ep.command(tile, m.InjectMotorFault(leg, MotorFaultKind.NONE))


def _describe(s: m.StateReport) -> str:
    return f"{s.mode.name}, {Fault(s.faults)!r}"


@case(
    "faults.stall",
    clause=clause("states.motor_faults"),
    title="a stalled leg → SAFE_HOLD with Fault.MOTOR, motion refused, cleared by Resume",
    budget_s=30.0,
)
async def stall(ep: Endpoint) -> None:
    rule = clause("states.motor_faults")
    tile = _fault_tile(ep)
    ep.touched(tile)
    lo = await ep.config(tile, ConfigKey.THETA_MIN)
    hi = await ep.config(tile, ConfigKey.THETA_MAX)
    vel = await ep.config(tile, ConfigKey.VEL_MAX)
    acc = await ep.config(tile, ConfigKey.ACC_MAX)
    start = await ep.settle(tile)
    # Drive the jammed leg to whichever limit is farther: its error grows past the bound.
    far = hi if abs(hi - start.joint_measured[LEG]) >= abs(lo - start.joint_measured[LEG]) else lo
    travel = abs(far - start.joint_measured[LEG])
    require(
        travel > 2 * STALL_ERROR_RAD,
        rule,
        f"room for a following error on leg {LEG}",
        expected=f"> {2 * STALL_ERROR_RAD} rad of travel",
        got=f"{travel:.3f} rad",
    )
    # Time for the move to reach the farther limit (trapezoid/triangle), then the stall time.
    move_s = max(2 * math.sqrt(travel / acc), travel / vel + vel / acc)
    try:
        await ep.command(tile, m.InjectMotorFault(LEG, MotorFaultKind.STALL))
        theta = list(start.joint_measured)
        theta[LEG] = far
        await ep.command(tile, m.SetJointAngles((theta[0], theta[1], theta[2])))
        s, ok = await ep.wait_state(
            tile, lambda r: bool(r.faults & Fault.MOTOR), within_s=move_s + STALL_TIME_S + 1.0
        )
        require(
            ok and s.mode == TileMode.SAFE_HOLD,
            rule,
            f"tile 0x{tile:04x} with leg {LEG} jammed during a move",
            expected="SAFE_HOLD with Fault.MOTOR",
            got=_describe(s),
        )
        await expect_nack(
            ep, tile, m.SetPose(*NEUTRAL), NackCode.LATCHED, rule, "SetPose while MOTOR latched"
        )
        await _clear(ep, tile)
        await ep.command(tile, m.Resume())
        s = await ep.state(tile)
        require(
            not s.faults & Fault.MOTOR,
            rule,
            f"tile 0x{tile:04x} after Resume with the stall gone",
            expected="Fault.MOTOR clear",
            got=_describe(s),
        )
    finally:
        await _clear(ep, tile)


@case(
    "faults.encoder",
    clause=clause("states.motor_faults"),
    title="an invalid encoder → SAFE_HOLD with Fault.ENCODER, kept through Resume until valid",
    budget_s=20.0,
)
async def encoder(ep: Endpoint) -> None:
    rule = clause("states.motor_faults")
    tile = _fault_tile(ep)
    ep.touched(tile)
    start = await ep.settle(tile)
    try:
        await ep.command(tile, m.InjectMotorFault(LEG, MotorFaultKind.ENCODER_INVALID))
        s, ok = await ep.wait_state(tile, lambda r: bool(r.faults & Fault.ENCODER), within_s=0.5)
        require(
            ok and s.mode == TileMode.SAFE_HOLD,
            rule,
            f"tile 0x{tile:04x} with leg {LEG}'s encoder invalid",
            expected="SAFE_HOLD with Fault.ENCODER within 0.5 s",
            got=_describe(s),
        )
        drift = max(abs(a - b) for a, b in zip(s.joint_target, start.joint_measured, strict=True))
        require(
            drift <= STALL_ERROR_RAD,
            rule,
            "hold target after the encoder fault",
            expected=f"the last valid angles ± {STALL_ERROR_RAD} rad",
            got=f"{drift:.4f} rad away",
        )
        await ep.command(tile, m.Resume())
        s = await ep.state(tile)
        require(
            bool(s.faults & Fault.ENCODER),
            rule,
            "Resume while the encoder is still invalid",
            expected="Fault.ENCODER kept",
            got=_describe(s),
        )
        await _clear(ep, tile)
        await ep.command(tile, m.Resume())
        s = await ep.state(tile)
        require(
            not s.faults & Fault.ENCODER,
            rule,
            "Resume with the encoder valid again",
            expected="Fault.ENCODER clear",
            got=_describe(s),
        )
    finally:
        await _clear(ep, tile)
