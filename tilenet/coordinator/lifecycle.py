"""Bringing the array up for a run, and leaving it safe afterwards.

:func:`set_up_array`: enumerate the array from the USB tile, discover it (tiles,
mounting yaws, links), read the strain margin the tiles enforce so the host's
material check uses the same one, resume every live tile (clears a watchdog
latch left by an earlier run), and hand what is missing — tiles that did not
answer, links that are down — to :class:`~tilenet.coordinator.liveness.Liveness`.

:func:`safe_hold`: broadcast Hold, then Hold to each live tile, bounded in time;
called on every way out of a run.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Mapping

from firmware_proto import messages as m
from firmware_proto.addresses import neighbour_coord
from firmware_proto.enums import ConfigKey
from firmware_proto.session import SessionError
from tilenet.aliases import TileIndex
from tilenet.control.config import RuntimeConfig
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.links import link_key
from tilenet.coordinator.liveness import Liveness
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient, ArrayTopology
from tilenet.host import requests as rq
from tilenet.host.requests import Outcome, TileRequest, Timeout

__all__ = ["SAFE_HOLD_S", "safe_hold", "set_up_array"]

#: Loop seconds :func:`safe_hold` may take at most.
SAFE_HOLD_S = 1.0


async def set_up_array(
    client: ArrayClient,
    geometry: ArrayGeometry,
    liveness: Liveness,
    events: EventSink,
    runtime: RuntimeConfig,
    *,
    enumerate_array: bool = True,
) -> tuple[ArrayTopology, ArrayGeometry]:
    """Enumerate, discover, read the strain margin, resume; returns (topology, geometry).

    The geometry returned carries the mounting yaws found and the tiles' strain
    margin. Raises :class:`~firmware_proto.session.SessionError` if the USB tile
    does not answer.
    """
    loop = asyncio.get_running_loop()
    if enumerate_array:
        await client.enumerate(settle_s=runtime.enumerate_settle_s)
    topo = await client.discover()
    grid = set(liveness.tiles)
    yaws = {rc: rec.yaw_turns for rc, rec in topo.tiles.items() if rc in grid}
    if yaws:
        geometry = geometry.with_yaws(yaws)
    liveness.absent([t for t in liveness.tiles if t not in topo.tiles], loop.time())
    _judge_links(topo, liveness, events, loop.time())
    geometry = await _read_strain_margin(client, geometry, events)
    await _each(client, [rq.resume(t) for t in liveness.live_tiles], events)
    events.emit(
        EventKind.ARRAY_READY,
        loop.time(),
        tiles=len(topo.tiles),
        grid=list(topo.grid),
        dead=[list(t) for t in sorted(liveness.dead)],
        dead_links=[[list(a), list(b)] for a, b in sorted(liveness.dead_links)],
        strain_margin=geometry.strain_margin,
    )
    return topo, geometry


def _judge_links(topo: ArrayTopology, liveness: Liveness, events: EventSink, now: float) -> None:
    """Links down at discovery become dead links; miswired ones are reported."""
    rows, cols = liveness.shape
    for rc, rec in topo.down:
        nb = rec.neighbour
        if nb is None:
            nb = neighbour_coord(rc[0], rc[1], rec.direction)
            if not (0 <= nb[0] < rows and 0 <= nb[1] < cols):
                continue
        liveness.link_down(link_key(rc, nb), rec.reason, now)
    for rc, rec in topo.miswired:
        events.emit(
            EventKind.LINK_MISWIRED, now, tile=list(rc), port=rec.port.name, reason=rec.reason
        )


async def _read_strain_margin(
    client: ArrayClient, geometry: ArrayGeometry, events: EventSink
) -> ArrayGeometry:
    """``geometry`` with the root tile's strain margin (unchanged if it cannot be read)."""
    root = client.root
    outcome = (await client.cycle([rq.get_config(root, ConfigKey.STRAIN_MARGIN)]))[root]
    now = asyncio.get_running_loop().time()
    if not isinstance(outcome, m.ConfigValue):
        events.emit(EventKind.STRAIN_MARGIN_UNREAD, now, tile=list(root), error=str(outcome))
        return geometry
    margin = outcome.value
    if abs(margin - geometry.strain_margin) <= 1e-6:
        return geometry
    events.emit(
        EventKind.STRAIN_MARGIN, now, host=geometry.strain_margin, tiles=margin, using=margin
    )
    return geometry.model_copy(update={"strain_margin": float(margin)})


async def safe_hold(
    client: ArrayClient, tiles: list[TileIndex], of: int, events: EventSink
) -> list[TileIndex]:
    """Put every tile in safe hold: broadcast Hold, then Hold to each of ``tiles``.

    Best effort and bounded (:data:`SAFE_HOLD_S`); returns the tiles that
    acknowledged (``of``: how many the grid has, for the ``safe_hold`` event).
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + SAFE_HOLD_S
    held: list[TileIndex] = []
    try:
        async with asyncio.timeout_at(deadline):
            with contextlib.suppress(SessionError):
                await client.broadcast(m.Hold())
        held = await _each(client, [rq.hold(t) for t in tiles], events, deadline=deadline)
    except TimeoutError:
        pass
    events.emit(EventKind.SAFE_HOLD, loop.time(), tiles=len(held), of=of)
    return held


async def _each(
    client: ArrayClient,
    requests: list[TileRequest[m.Ack]],
    events: EventSink,
    *,
    deadline: float | None = None,
) -> list[TileIndex]:
    """Run ``requests`` as one cycle; the tiles that acknowledged, sorted. Failures are
    emitted (``request_failed``); a link that fails underneath gives none."""
    try:
        outcomes: Mapping[TileIndex, Outcome[m.Ack]] = await client.cycle(
            requests, deadline=deadline
        )
    except SessionError as exc:  # the link failed underneath: every request with it
        outcomes = {req.tile: Timeout() for req in requests}
        errors = dict.fromkeys(outcomes, str(exc))
    else:
        errors = {
            t: str(o)
            for t, o in outcomes.items()
            if not isinstance(o, m.Ack) and not (isinstance(o, Timeout) and o.deadline_passed)
        }
    now = asyncio.get_running_loop().time()
    for req in requests:
        if req.tile in errors:
            events.emit(
                EventKind.REQUEST_FAILED,
                now,
                tile=list(req.tile),
                command=type(req.body).__name__,
                error=errors[req.tile],
            )
    done = [t for t, o in outcomes.items() if isinstance(o, m.Ack)]
    return sorted(done)
