"""The bring-up checks of ``tilenet check``, one async function per check, over an ArrayClient.

Each check returns a :class:`CheckItem` (pass, fail or skip, with a one-line
detail) and never raises for what a tile answers: a refusal or a silence is the
check's verdict, not an error. Every check leaves the tile as it found it
(latches cleared with Resume, legs back at their starting angles), so they can
run in any order and again. Joint angles rad (tile frame), times loop seconds.

* **links** — a GetNeighbours walk (:meth:`ArrayClient.discover`): every tile of
  the grid answers, no link down, none miswired.
* **faults** — after Resume, no ``Fault.ENCODER`` / ``Fault.MOTOR``.
* **encoder directions** — every leg moved by :data:`PROBE_RAD` (toward the
  middle of its range): the measured change has the commanded sign and is within
  25 % of it (a reversed encoder reads the opposite sign; a stalled leg or a dead
  encoder reads nothing).
* **joint limits** — a command :data:`BEYOND_RAD` past either limit on each leg is
  refused JOINT_LIMIT without moving; a move to the upper limit on every leg is
  accepted, no joint target (the setpoint) ever passes the limit, and no measured
  angle passes it by more than :data:`LIMIT_TOL_RAD` (the servo's overshoot; the
  detail gives the largest seen).
* **calibration** — store a calibration one count off on each leg, read it back,
  restore the original, read it back (skipped when none is stored yet).
* **watchdog** — one Heartbeat arms it; silence for the timeout → SAFE_HOLD with
  WATCHDOG_LATCHED; Resume clears it.
* **e-stop** — EmergencyStop → ESTOP with ESTOP_LATCHED, SetPose refused LATCHED;
  Resume clears it.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey, Fault, NackCode, TileMode
from firmware_proto.messages import ENCODER_COUNTS
from firmware_proto.session import Nacked, SessionError
from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.host import ArrayClient

__all__ = [
    "BEYOND_RAD",
    "PROBE_RAD",
    "TILE_CHECKS",
    "CheckItem",
    "check_links",
    "run_tile_check",
]

COUNT_RAD = 2 * math.pi / ENCODER_COUNTS
#: Size of the encoder-direction probe move, rad (≈ 130 counts; below the 0.1 rad
#: stall bound, so a jammed leg shows as "did not move", not as a trip).
PROBE_RAD = 0.05
#: How far past a limit the refused commands go, rad.
BEYOND_RAD = 0.05
#: How far a *measured* angle may pass a limit, rad: the servo overshoots a target
#: by a few counts when it arrives (the simulated SimpleFOC loop by 3–4 counts,
#: 1.3 mrad, at the default limits). Assumption: the mechanism's hard stops sit
#: further than 0.01 rad (0.57°) beyond the software limits 0…7π/18. The setpoints
#: themselves are held to the limit exactly (docs/protocol.md §8).
LIMIT_TOL_RAD = 0.01
#: float32 rounding of the reported joint targets, rad.
_F32_TOL = 1e-6
#: Loop seconds a move may take to come to rest (beyond its own profile).
REST_S = 10.0
#: Interval of the state polls, s.
POLL_S = 0.05

Theta = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class CheckItem:
    """One line of the checklist: which check, where, the verdict and why."""

    check: str
    #: ``"array"`` or a tile ``(row, col)``.
    scope: str
    #: True pass, False fail, None skipped.
    ok: bool | None
    detail: str

    @property
    def outcome(self) -> str:
        return "skip" if self.ok is None else "pass" if self.ok else "fail"


class _Failed(Exception):
    """A check's verdict is fail (``str(exc)`` says why)."""


def _faults(bits: int) -> str:
    names = [str(f.name) for f in Fault if f and bits & f]
    return ", ".join(names) or "none"


async def _state(client: ArrayClient, tile: TileIndex) -> m.StateReport:
    return await client.state(tile)


async def _at_rest(client: ArrayClient, tile: TileIndex) -> m.StateReport:
    """Poll until the tile is not moving (then one more report: the legs lag a little)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + REST_S
    await asyncio.sleep(POLL_S)
    while True:
        s = await _state(client, tile)
        if not s.moving:
            await asyncio.sleep(0.2)
            return await _state(client, tile)
        if loop.time() >= deadline:
            raise _Failed(f"still moving {REST_S:g} s after the command")
        await asyncio.sleep(POLL_S)


async def _move(client: ArrayClient, tile: TileIndex, theta: Theta) -> m.StateReport:
    try:
        await client.set_joint_angles(tile, theta)
    except Nacked as exc:
        raise _Failed(f"SetJointAngles{_fmt(theta)} refused {exc.code.name}") from None
    return await _at_rest(client, tile)


def _fmt(theta: Theta | tuple[float, ...]) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in theta) + ")"


# --------------------------------------------------------------------------- array


async def check_links(client: ArrayClient) -> CheckItem:
    """Every tile of the grid answered, no link down or miswired."""
    topo = await client.discover()
    problems = [f"missing {rc}" for rc in topo.missing]
    problems += [f"{rc} port {rec.port.name} down" for rc, rec in topo.down]
    problems += [f"{rc} port {rec.port.name} miswired: {rec.reason}" for rc, rec in topo.miswired]
    rows, cols = topo.grid
    head = f"{len(topo)} of {rows * cols} tiles answered ({rows}x{cols})"
    if problems:
        return CheckItem("links", "array", False, head + "; " + "; ".join(problems))
    return CheckItem("links", "array", True, head + ", every link up and wired as the grid")


# --------------------------------------------------------------------------- one tile


async def _faults_check(client: ArrayClient, tile: TileIndex) -> str:
    await client.resume(tile)
    s = await _state(client, tile)
    bad = s.faults & (Fault.ENCODER | Fault.MOTOR)
    if bad:
        raise _Failed(f"{_faults(bad)} after Resume (mode {TileMode(s.mode).name})")
    return f"no motor fault (bits: {_faults(s.faults)})"


async def _directions_check(client: ArrayClient, tile: TileIndex) -> str:
    lo = await client.get_config(tile, ConfigKey.THETA_MIN)
    hi = await client.get_config(tile, ConfigKey.THETA_MAX)
    start = await _at_rest(client, tile)
    theta0 = start.joint_measured
    mid = (lo + hi) / 2
    step = tuple(PROBE_RAD if t < mid else -PROBE_RAD for t in theta0)
    probe: Theta = (theta0[0] + step[0], theta0[1] + step[1], theta0[2] + step[2])
    try:
        moved = await _move(client, tile, probe)
    finally:
        await _move(client, tile, (theta0[0], theta0[1], theta0[2]))
    delta = [b - a for a, b in zip(theta0, moved.joint_measured, strict=True)]
    wrong = [
        f"leg {i + 1} moved {d:+.4f} rad for {s:+.3f}"
        for i, (d, s) in enumerate(zip(delta, step, strict=True))
        if math.copysign(1.0, d) != math.copysign(1.0, s) or abs(d - s) > 0.25 * abs(s)
    ]
    if wrong:
        raise _Failed("; ".join(wrong) + " (reversed encoder, jammed leg or dead encoder)")
    return "legs moved " + ", ".join(f"{d:+.4f}" for d in delta) + f" rad for ±{PROBE_RAD}"


async def _refused_beyond(client: ArrayClient, tile: TileIndex, theta0: Theta) -> list[str]:
    lo = await client.get_config(tile, ConfigKey.THETA_MIN)
    hi = await client.get_config(tile, ConfigKey.THETA_MAX)
    wrong = []
    for leg in range(3):
        for beyond in (hi + BEYOND_RAD, lo - BEYOND_RAD):
            theta = list(theta0)
            theta[leg] = beyond
            try:
                await client.set_joint_angles(tile, (theta[0], theta[1], theta[2]))
                wrong.append(f"leg {leg + 1} at {beyond:.3f} rad accepted")
                await client.hold(tile)
            except Nacked as exc:
                if exc.code is not NackCode.JOINT_LIMIT:
                    wrong.append(f"leg {leg + 1} at {beyond:.3f} rad refused {exc.code.name}")
    return wrong


async def _limits_check(client: ArrayClient, tile: TileIndex) -> str:
    start = await _at_rest(client, tile)
    theta0: Theta = (start.joint_measured[0], start.joint_measured[1], start.joint_measured[2])
    wrong = await _refused_beyond(client, tile, theta0)
    hi = await client.get_config(tile, ConfigKey.THETA_MAX)
    peak = target_peak = -math.inf
    try:
        await client.set_joint_angles(tile, (hi, hi, hi))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + REST_S
        await asyncio.sleep(POLL_S)  # a report right after the command may predate it
        while True:
            s = await _state(client, tile)
            peak = max(peak, *s.joint_measured)
            target_peak = max(target_peak, *s.joint_target)
            if not s.moving or loop.time() > deadline:
                break
            await asyncio.sleep(POLL_S)
    except Nacked as exc:
        wrong.append(f"a move to the upper limit {hi:.3f} rad refused {exc.code.name}")
    finally:
        await _move(client, tile, theta0)
    if target_peak > hi + _F32_TOL:
        wrong.append(f"joint target {target_peak:.5f} rad, beyond the limit {hi:.5f}")
    if peak > hi + LIMIT_TOL_RAD:
        wrong.append(f"measured {peak:.4f} rad, beyond the limit {hi:.4f} + {LIMIT_TOL_RAD}")
    if wrong:
        raise _Failed("; ".join(wrong))
    over = (peak - hi) / COUNT_RAD
    return (
        f"{BEYOND_RAD} rad past either limit refused on every leg; at the upper limit "
        f"{hi:.4f} rad the measured peak was {peak:.4f} ({over:+.1f} counts)"
    )


async def _calibration_check(client: ArrayClient, tile: TileIndex) -> str | None:
    s = await _state(client, tile)
    if s.faults & Fault.NOT_CALIBRATED:
        return None
    c0 = await client.calibration(tile)
    zero0 = (c0.zero[0], c0.zero[1], c0.zero[2])
    rev0 = (c0.reversed[0], c0.reversed[1], c0.reversed[2])
    zero1 = ((zero0[0] + 1) % ENCODER_COUNTS, (zero0[1] + 1) % ENCODER_COUNTS, zero0[2])
    zero1 = (zero1[0], zero1[1], (zero0[2] + 1) % ENCODER_COUNTS)
    try:
        await client.set_calibration(tile, zero1, rev0)
        c1 = await client.calibration(tile)
    finally:
        await client.set_calibration(tile, zero0, rev0)
    c2 = await client.calibration(tile)
    if tuple(c1.zero) != zero1:
        raise _Failed(f"stored zero {zero1}, read back {tuple(c1.zero)}")
    if tuple(c2.zero) != zero0 or tuple(c2.reversed) != rev0:
        raise _Failed(f"restored {zero0}, read back {tuple(c2.zero)}")
    kept = "persisted" if c2.persisted else "NOT persisted (lost at power-off)"
    return f"zero {zero0} stored +1 count, read back, restored; {kept}"


async def _watchdog_check(client: ArrayClient, tile: TileIndex) -> str:
    timeout = await client.get_config(tile, ConfigKey.HEARTBEAT_TIMEOUT)
    await client.session.command(m.Heartbeat(), dst=client.address(tile))
    await asyncio.sleep(timeout + 0.3)
    s = await _state(client, tile)
    latched = bool(s.faults & Fault.WATCHDOG_LATCHED) and s.mode == TileMode.SAFE_HOLD
    await client.resume(tile)
    after = await _state(client, tile)
    if not latched:
        raise _Failed(
            f"{timeout:g} s after the last Heartbeat: {TileMode(s.mode).name}, "
            f"faults {_faults(s.faults)} (expected SAFE_HOLD, WATCHDOG_LATCHED)"
        )
    if after.faults & Fault.WATCHDOG_LATCHED:
        raise _Failed("WATCHDOG_LATCHED still set after Resume")
    return f"latched {timeout:g} s after the last Heartbeat; Resume cleared it"


async def _estop_check(client: ArrayClient, tile: TileIndex) -> str:
    await client.estop(tile)
    try:
        await _at_rest(client, tile)
        s = await _state(client, tile)
        refused = False
        try:
            await client.set_pose(tile, NEUTRAL_POSE)
        except Nacked as exc:
            refused = exc.code is NackCode.LATCHED
    finally:
        await client.resume(tile)
    after = await _state(client, tile)
    if not (s.faults & Fault.ESTOP_LATCHED and s.mode == TileMode.ESTOP):
        raise _Failed(f"after EmergencyStop: {TileMode(s.mode).name}, faults {_faults(s.faults)}")
    if not refused:
        raise _Failed("SetPose while e-stopped was not refused LATCHED")
    if after.faults & Fault.ESTOP_LATCHED:
        raise _Failed("ESTOP_LATCHED still set after Resume")
    return "ESTOP latched, SetPose refused LATCHED, Resume cleared it"


#: The per-tile checks in checklist order: (name, check → detail, or None = skipped).
TILE_CHECKS: tuple[tuple[str, Callable[[ArrayClient, TileIndex], Awaitable[str | None]]], ...] = (
    ("faults", _faults_check),
    ("encoder directions", _directions_check),
    ("joint limits", _limits_check),
    ("calibration", _calibration_check),
    ("watchdog", _watchdog_check),
    ("e-stop", _estop_check),
)

_SKIP_REASON = {"calibration": "no calibration stored yet (tilenet tile calibrate stores one)"}


async def run_tile_check(
    client: ArrayClient,
    tile: TileIndex,
    name: str,
    check: Callable[[ArrayClient, TileIndex], Awaitable[str | None]],
) -> CheckItem:
    """One check on one tile; a refusal or silence becomes its fail line."""
    scope = f"{tile}"
    try:
        detail = await check(client, tile)
    except _Failed as exc:
        return CheckItem(name, scope, False, str(exc))
    except Nacked as exc:
        return CheckItem(
            name, scope, False, f"{type(exc.request.body).__name__} refused {exc.code.name}"
        )
    except SessionError as exc:
        return CheckItem(name, scope, False, f"no answer: {exc}")
    if detail is None:
        return CheckItem(name, scope, None, _SKIP_REASON.get(name, "does not apply"))
    return CheckItem(name, scope, True, detail)
