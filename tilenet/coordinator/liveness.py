"""Which tiles and links the coordinator plans with: the judgement, no I/O.

A tile that misses ``dead_after`` requests in a row, or reports a latched fault,
is **dead**: the controller plans around it and it is sent nothing but state
polls. One that answers again (a routing detour healed, a cable was re-seated)
is **revived** — unless it was absent at discovery (it has no address on the
array, so it is never polled). A link reported down at discovery, or by either
of its tiles during the run (:func:`~tilenet.coordinator.links.link_verdicts`),
is dead until both its ends report it up again.

Every verdict is emitted on the :class:`~tilenet.coordinator.events.EventSink`
and raises :attr:`Liveness.changed`, which the coordinator turns into a replan
(:meth:`~tilenet.control.Controller.set_faults`) at its next tick.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from firmware_proto import messages as m
from firmware_proto.enums import Fault
from tilenet.aliases import TileIndex
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.links import GridLink, link_verdicts

__all__ = ["LATCHED", "Liveness"]

#: Faults that make a tile refuse motion until a human intervenes.
LATCHED = Fault.WATCHDOG_LATCHED | Fault.ESTOP_LATCHED


def _tiles(link: GridLink) -> list[list[int]]:
    return [list(link[0]), list(link[1])]


class Liveness:
    """Dead tiles and links of a ``shape`` (rows, cols) grid; see the module docstring."""

    def __init__(self, shape: tuple[int, int], *, dead_after: int, events: EventSink) -> None:
        self.shape = shape
        self.dead_after = dead_after
        self.events = events
        self.dead: set[TileIndex] = set()
        self.dead_links: set[GridLink] = set()
        #: Tiles absent at discovery: not polled, never revived.
        self.never_seen: set[TileIndex] = set()
        #: A verdict changed since :meth:`take_changed` was last called.
        self.changed = False
        self._failures: dict[TileIndex, int] = {}

    @property
    def tiles(self) -> list[TileIndex]:
        """Every tile of the grid, row-major."""
        return [(r, c) for r in range(self.shape[0]) for c in range(self.shape[1])]

    @property
    def live_tiles(self) -> list[TileIndex]:
        return [t for t in self.tiles if t not in self.dead]

    @property
    def addressable(self) -> list[TileIndex]:
        """Tiles that answered discovery (dead or not): the ones worth polling."""
        return [t for t in self.tiles if t not in self.never_seen]

    def take_changed(self) -> bool:
        """Whether a verdict changed since the last call (and clear the flag)."""
        changed, self.changed = self.changed, False
        return changed

    # -------------------------------------------------------------- discovery

    def absent(self, tiles: Iterable[TileIndex], now: float) -> None:
        """``tiles`` did not answer discovery: dead for good."""
        for t in tiles:
            self.never_seen.add(t)
            self.declare_dead(t, "did not answer discovery", now)

    def link_down(self, link: GridLink, reason: str, now: float) -> None:
        """Discovery found ``link`` unusable."""
        if link not in self.dead_links:
            self.dead_links.add(link)
            self.changed = True
            self.events.emit(EventKind.LINK_DOWN, now, tiles=_tiles(link), reason=reason)

    # -------------------------------------------------------------- tiles

    def answered(self, t: TileIndex, now: float) -> bool:
        """``t`` answered a request; True if that revived it (what it was told is unknown)."""
        self._failures.pop(t, None)
        if t in self.dead and t not in self.never_seen:
            self.dead.discard(t)
            self.changed = True
            self.events.emit(EventKind.TILE_ALIVE, now, tile=list(t))
            return True
        return False

    def missed(self, t: TileIndex, now: float) -> None:
        """``t`` did not answer a request (after the session's retries)."""
        n = self._failures.get(t, 0) + 1
        self._failures[t] = n
        self.events.emit(EventKind.NO_REPLY, now, tile=list(t), consecutive=n)
        if n >= self.dead_after:
            self.declare_dead(t, f"{n} requests unanswered", now)

    def declare_dead(self, t: TileIndex, reason: str, now: float) -> None:
        if t in self.dead:
            return
        self.dead.add(t)
        self.changed = True
        self.events.emit(EventKind.TILE_DEAD, now, tile=list(t), reason=reason)

    def reported(self, t: TileIndex, report: m.StateReport, now: float) -> bool:
        """``t`` sent its StateReport: dead if it is latched, else answered (True: revived)."""
        if report.faults & LATCHED:
            reason = f"latched fault 0x{report.faults:04x} (mode {report.mode.name})"
            self.declare_dead(t, reason, now)
            return False
        return self.answered(t, now)

    # -------------------------------------------------------------- links

    def judge_links(
        self, reports: Mapping[TileIndex, m.NeighbourReport], now: float
    ) -> dict[GridLink, bool]:
        """Update :attr:`dead_links` from the NeighbourReports of one poll; the verdicts.

        A link either reporting end says is down becomes dead (``link_dead``); a
        dead link both ends say is up again is removed (``link_alive``).
        """
        verdicts = link_verdicts(reports, self.shape)
        for link, usable in sorted(verdicts.items()):
            if not usable and link not in self.dead_links:
                self.dead_links.add(link)
                self.changed = True
                by = [list(t) for t in link if t in reports]
                self.events.emit(EventKind.LINK_DEAD, now, tiles=_tiles(link), reported_by=by)
            elif usable and link in self.dead_links and all(t in reports for t in link):
                self.dead_links.discard(link)
                self.changed = True
                self.events.emit(EventKind.LINK_ALIVE, now, tiles=_tiles(link))
        return verdicts
