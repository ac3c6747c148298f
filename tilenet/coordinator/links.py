"""Link liveness during a run: which tile-to-tile cables are usable, from NeighbourReports.

Pure functions (no I/O). The coordinator polls ``GetNeighbours`` of the live
tiles at a low rate (:func:`link_poll_period_s` keeps the polls within a share
of the root's link) and hands the replies to :func:`link_verdicts`; a link that
became unusable blocks the INTER_TILE strip between its two tiles in the planner
(the strip's material check is blind and its two tiles can no longer exchange
poses), and one that works again unblocks it.

A **link** is the unordered pair of edge-adjacent tiles, stored as
``(min(a, b), max(a, b))`` in (row, col) grid coordinates. Ports in a
NeighbourReport are physical; a tile's mounting yaw (in the report) turns them
into array directions.
"""

from __future__ import annotations

from collections.abc import Mapping

from firmware_proto import messages as m
from firmware_proto.addresses import HOST, Port, direction_of_port, neighbour_coord
from firmware_proto.budget import frames_per_second, wire_bytes
from firmware_proto.constants import DEFAULT_BAUD
from tilenet.aliases import TileIndex

__all__ = ["GridLink", "link_key", "link_poll_period_s", "link_verdicts", "poll_wire_bytes"]

GridLink = tuple[TileIndex, TileIndex]
_CARDINAL = (Port.N, Port.E, Port.S, Port.W)


def link_key(a: TileIndex, b: TileIndex) -> GridLink:
    """The link between edge neighbours ``a`` and ``b``, ordered (smaller tile first)."""
    return (a, b) if a <= b else (b, a)


def link_verdicts(
    reports: Mapping[TileIndex, m.NeighbourReport], shape: tuple[int, int]
) -> dict[GridLink, bool]:
    """Usable (True) or not for every in-grid link at least one reporting tile has.

    A link is usable only if **every** end that reported says its port is up: one
    end that stopped hearing the other is enough to lose the strip (forwarding
    detours around it, but the two tiles no longer exchange NeighbourPose, so
    their strain check across it is blind). Links to off-grid directions (the
    array edge) are left out, and so are links no reporting tile has.
    """
    rows, cols = shape
    out: dict[GridLink, bool] = {}
    for rc, rep in reports.items():
        for port in _CARDINAL:
            direction = direction_of_port(port, rep.yaw)
            nb = neighbour_coord(rc[0], rc[1], direction)
            if not (0 <= nb[0] < rows and 0 <= nb[1] < cols):
                continue
            key = link_key(rc, nb)
            up = bool(rep.link_up[port])
            out[key] = out.get(key, True) and up
    return out


def poll_wire_bytes() -> int:
    """Wire bytes of one GetNeighbours request and its NeighbourReport reply."""
    request = m.Message(m.GetNeighbours(), seq=0xFFFF, src=HOST, dst=0x7FFF)
    reply = m.Message(
        m.NeighbourReport(
            yaw=3,
            link_up=(True,) * 4,
            neighbour=(0x7FFF,) * 4,
            neighbour_port=(255,) * 4,
            miswired=(True,) * 4,
        ),
        seq=0xFFFF,
        src=0x7FFF,
        dst=HOST,
    )
    return wire_bytes(request) + wire_bytes(reply)


def link_poll_period_s(
    n_tiles: int, *, floor_s: float, share: float = 0.05, baud: float = DEFAULT_BAUD
) -> float:
    """Seconds between link polls of ``n_tiles`` tiles: at least ``floor_s``, and long
    enough that the polls use at most ``share`` of one link at ``baud``.

    Every poll crosses the root's USB link, so that is the binding one: one round
    is ``n_tiles`` request/reply pairs of :func:`poll_wire_bytes` each.
    """
    if not floor_s > 0:
        raise ValueError(f"floor_s must be > 0 s, got {floor_s}")
    if not 0 < share <= 1:
        raise ValueError(f"share must be in (0, 1], got {share}")
    if n_tiles <= 0:
        return floor_s
    pairs_per_s = frames_per_second(poll_wire_bytes(), baud) * share
    return max(floor_s, n_tiles / pairs_per_s)
