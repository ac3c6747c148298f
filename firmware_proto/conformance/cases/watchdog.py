"""Heartbeat watchdog: armed by the first heartbeat, trips to safe hold, latched until Resume."""

from __future__ import annotations

import asyncio

from firmware_proto import messages as m
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import NEUTRAL, Endpoint
from firmware_proto.conformance.expect import expect_nack
from firmware_proto.enums import ConfigKey, Fault, NackCode, TileMode


def _latched(s: m.StateReport) -> bool:
    return bool(s.faults & Fault.WATCHDOG_LATCHED)


async def _beats(ep: Endpoint, count: int, period_s: float) -> None:
    """``count`` heartbeats ``period_s`` apart from the session's heartbeat loop
    (HostSession.keep_alive), then wait out the last period: one period after the
    last beat, as a host that stops beating would."""
    async with asyncio.TaskGroup() as tg:
        loop = tg.create_task(ep.session.keep_alive(period_s))
        await asyncio.sleep((count - 0.5) * period_s)  # mid-way after the last beat
        loop.cancel()
    await asyncio.sleep(period_s / 2)


@case(
    "states.heartbeat_loss",
    clause=clause("states.watchdog"),
    title="heartbeat loss → safe hold, latched through later heartbeats until Resume",
    budget_s=40.0,
)
async def heartbeat_loss(ep: Endpoint) -> None:
    rule = clause("states.watchdog")
    tiles = ep.tiles
    timeout = max([await ep.config(t, ConfigKey.HEARTBEAT_TIMEOUT) for t in tiles])
    for tile in tiles:
        ep.touched(tile)
    # Fed: the watchdog must not trip while heartbeats arrive every timeout/4. They are
    # broadcast, as §8.2 advises, so every tile is fed at once whatever the array size;
    # they keep coming while every tile is asked (on a slow link, asking 16 tiles takes
    # longer than the timeout).
    fed: dict[int, m.StateReport] = {}
    async with asyncio.TaskGroup() as tg:
        beating = tg.create_task(ep.session.keep_alive(timeout / 4))
        try:
            await asyncio.sleep(2 * timeout)
            for tile in tiles:
                fed[tile] = await ep.state(tile)
        finally:
            beating.cancel()  # (judged below: a failure inside the group would be wrapped)
    await asyncio.sleep(timeout / 8)  # mid-way to the next beat, as a host that stops
    for tile, s in fed.items():
        require(
            not _latched(s) and s.mode != TileMode.SAFE_HOLD,
            rule,
            f"tile 0x{tile:04x} while heartbeats arrive",
            expected="not latched",
            got=f"{s.mode.name}, {Fault(s.faults)!r}",
        )
    # Starved: every tile trips within timeout (+ margin for one setpoint period and polling).
    await asyncio.sleep(timeout)
    for tile in tiles:
        s, ok = await ep.wait_state(tile, _latched, within_s=max(0.25, timeout))
        require(
            ok and s.mode == TileMode.SAFE_HOLD,
            rule,
            f"tile 0x{tile:04x} after {timeout:g} s without heartbeat",
            expected="SAFE_HOLD with WATCHDOG_LATCHED",
            got=f"{s.mode.name}, {Fault(s.faults)!r}",
        )
    # Latched: heartbeats do not clear it, motion is refused.
    await _beats(ep, 2, timeout / 4)
    for tile in tiles:
        s = await ep.state(tile)
        require(
            _latched(s),
            rule,
            f"tile 0x{tile:04x} after a heartbeat while latched",
            expected="still WATCHDOG_LATCHED",
            got=f"{s.mode.name}, {Fault(s.faults)!r}",
        )
        await expect_nack(
            ep,
            tile,
            m.SetPose(*NEUTRAL),
            NackCode.LATCHED,
            rule,
            f"SetPose to tile 0x{tile:04x} while latched",
        )
    # Resume clears the latch.
    for tile in tiles:
        await ep.command(tile, m.Resume())
        s = await ep.state(tile)
        require(
            not _latched(s),
            rule,
            f"tile 0x{tile:04x} after Resume",
            expected="WATCHDOG_LATCHED clear",
            got=Fault(s.faults),
        )
