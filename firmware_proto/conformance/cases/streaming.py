"""State streaming: StreamState(rate) sends StateReports to the requester within the link budget."""

from __future__ import annotations

import asyncio

from firmware_proto import messages as m
from firmware_proto.budget import granted_stream_rate_hz
from firmware_proto.conformance.case import CaseSkipped, case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.enums import Capability, ConfigKey

#: Requested stream rate, Hz; below the 1 Mbaud cap for up to 32 tiles (13 Hz at 32).
_RATE_HZ = 10.0
#: How long the stream is counted, s.
_WINDOW_S = 2.0
#: Tolerance on the granted rate read back (float32 of the cap), relative.
_GRANT_REL_TOL = 1e-3


def _reports_from(frames: list[m.Message], tile: int) -> int:
    """Distinct StateReports ``tile`` sent: copies of one frame (same seq) count once.

    The rate is the tile's; a frame reaching the host twice is a forwarding fault,
    judged by the forwarding cases, not a faster stream.
    """
    return len({f.seq for f in frames if f.src == tile and isinstance(f.body, m.StateReport)})


async def _granted(ep: Endpoint, tile: int, rule: str) -> float:
    """StreamState(_RATE_HZ) on ``tile``; the rate it grants (GetConfig STREAM_RATE, §1.3),
    checked against the cap for the shape the suite told it at enumeration."""
    rows, cols = ep.shape or (0, 0)
    baud = await ep.config(tile, ConfigKey.LINK_BAUD)
    expected = granted_stream_rate_hz(_RATE_HZ, rows, cols, baud)
    await ep.command(tile, m.StreamState(_RATE_HZ))
    reply = await ep.session.call(
        m.GetConfig(ConfigKey.STREAM_RATE), dst=tile, expect=m.ConfigValue
    )
    require(
        abs(reply.value - expected) <= _GRANT_REL_TOL * expected,
        rule,
        f"granted rate (ConfigValue STREAM_RATE) of tile 0x{tile:04x} for {_RATE_HZ:g} Hz "
        f"on a {rows}×{cols} array at {baud:g} baud",
        expected=f"{expected:.4g} Hz",
        got=f"{reply.value:.4g} Hz",
    )
    return expected


@case(
    "state.stream",
    clause=clause("state.stream"),
    title="StreamState(rate) streams StateReport at the granted rate until StreamState(0)",
)
async def stream(ep: Endpoint) -> None:
    rule = clause("state.stream")
    tile = ep.topology.farthest
    if not ep.has_capability(tile, Capability.STREAM_STATE):
        raise CaseSkipped("the tile lacks Capability.STREAM_STATE")
    ep.touched(tile)
    ep.session.drain_unsolicited()
    with ep.session.capture() as seen:
        expected = await _granted(ep, tile, rule)
        await asyncio.sleep(_WINDOW_S)
        await ep.command(tile, m.StreamState(0.0))
        streamed = _reports_from(seen, tile)
        await asyncio.sleep(0.2)  # reports already on the way may still arrive
        after_stop = _reports_from(seen, tile)
        await asyncio.sleep(1.0)
        late = _reports_from(seen, tile) - after_stop
    lo, hi = int(expected * _WINDOW_S * 0.6), int(expected * _WINDOW_S * 1.4) + 1
    require(
        lo <= streamed <= hi,
        rule,
        f"StateReports from tile 0x{tile:04x} in {_WINDOW_S:g} s at {expected:.3g} Hz",
        expected=f"{lo}..{hi}",
        got=streamed,
    )
    queued = [f for f in ep.session.drain_unsolicited() if isinstance(f.body, m.StateReport)]
    require(
        len(queued) >= streamed,
        rule,
        "streamed reports delivered to the host session's unsolicited queue",
        expected=f"≥ {streamed}",
        got=len(queued),
    )
    require(late == 0, rule, "StateReports after StreamState(0)", expected=0, got=late)
