"""Hold and Vibrate: safe hold where the legs are measured (§8.1), and the r oscillation (§7.2)."""

from __future__ import annotations

import asyncio
import math

from firmware_proto import messages as m
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.cases.motion import POSE_TOL_RAD, TARGET
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import REST_TOL_RAD, Endpoint, joint_error
from firmware_proto.enums import ConfigKey, TileMode

#: Vibrate request: amplitude (mm) and frequency (Hz); small enough for every θ limit.
_AMPLITUDE_MM = 3.0
_FREQUENCY_HZ = 2.0
#: How long r is sampled while vibrating, s (several periods).
_SAMPLE_S = 1.5
#: Fraction of the requested peak-to-peak r that must be seen (the tile may scale A
#: down to stay within its θ limits, §7.2, but not to nothing at the neutral pose).
_MIN_SWING = 0.25


@case(
    "states.hold",
    clause=clause("states.hold"),
    title="Hold mid-move stops the legs where they are measured: SAFE_HOLD, targets = measured",
    budget_s=20.0,
)
async def hold(ep: Endpoint) -> None:
    rule = clause("states.hold")
    tile = ep.root
    await ep.settle(tile)
    await ep.set_pose(tile, TARGET)
    await asyncio.sleep(0.15)  # mid-move: the trapezoid to TARGET takes longer
    moving = await ep.state(tile)
    await ep.command(tile, m.Hold())
    await ep.quiet()
    held = await ep.state(tile)
    require(
        held.mode == TileMode.SAFE_HOLD,
        rule,
        "mode after Hold",
        expected="SAFE_HOLD",
        got=held.mode.name,
    )
    require(not held.moving, rule, "moving after Hold", expected=False, got=True)
    require(
        joint_error(held) <= REST_TOL_RAD,
        rule,
        "|θ_measured − θ_target| after Hold (targets = the measured angles)",
        expected=f"≤ {REST_TOL_RAD:.2e} rad",
        got=f"{joint_error(held):.2e} rad",
    )
    require(
        moving.moving and abs(held.phi - TARGET[1]) > POSE_TOL_RAD,
        rule,
        "held short of the move's end (Hold is not a Stop at the target)",
        expected=f"φ ≠ {TARGET[1]} rad by > {POSE_TOL_RAD} (moving when held)",
        got=f"φ {held.phi:.4f} rad (moving when held: {moving.moving})",
    )
    await ep.quiet()
    later = await ep.state(tile)
    drift = max(abs(a - b) for a, b in zip(later.joint_target, held.joint_target, strict=True))
    require(drift == 0.0, rule, "targets stay put in SAFE_HOLD", expected=0.0, got=drift)


@case(
    "motion.vibrate",
    clause=clause("motion.vibrate"),
    title="Vibrate(A, f) oscillates r about the target (mode VIBRATING); Vibrate(0) stops it",
    budget_s=20.0,
)
async def vibrate(ep: Endpoint) -> None:
    rule = clause("motion.vibrate")
    tile = ep.root
    base = await ep.settle(tile)
    await ep.command(tile, m.Vibrate(_AMPLITUDE_MM, _FREQUENCY_HZ))
    lo, hi = math.inf, -math.inf
    modes: set[TileMode] = set()
    theta_min = await ep.config(tile, ConfigKey.THETA_MIN)
    theta_max = await ep.config(tile, ConfigKey.THETA_MAX)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + _SAMPLE_S
    while loop.time() < deadline:
        report = await ep.state(tile)
        lo, hi = min(lo, report.r), max(hi, report.r)
        modes.add(report.mode)
        outside = [t for t in report.joint_target if not theta_min <= t <= theta_max]
        require(
            not outside,
            rule,
            "joint targets while vibrating within [THETA_MIN, THETA_MAX]",
            expected=f"[{theta_min:.4f}, {theta_max:.4f}] rad",
            got=outside,
        )
        await asyncio.sleep(0.02)
    swing = hi - lo
    require(
        TileMode.VIBRATING in modes,
        rule,
        "mode while vibrating",
        expected="VIBRATING",
        got=sorted(x.name for x in modes),
    )
    require(
        _MIN_SWING * 2 * _AMPLITUDE_MM <= swing <= 2 * _AMPLITUDE_MM + 1.0,
        rule,
        f"measured r swing over {_SAMPLE_S:g} s for A = {_AMPLITUDE_MM:g} mm",
        expected=f"{_MIN_SWING * 2 * _AMPLITUDE_MM:.2f}..{2 * _AMPLITUDE_MM + 1.0:.2f} mm",
        got=f"{swing:.3f} mm (r {lo:.3f}..{hi:.3f}, base {base.r:.3f})",
    )
    await ep.command(tile, m.Vibrate(0.0, 0.0))
    stopped, ok = await ep.wait_state(tile, lambda s: s.mode != TileMode.VIBRATING, within_s=1.0)
    require(ok, rule, "mode after Vibrate(0)", expected="not VIBRATING", got=stopped.mode.name)
