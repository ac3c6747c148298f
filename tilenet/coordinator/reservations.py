"""Which object each tile serves now, and when an object may take the next ones.

Theory of operation. The coordinator holds, for every object on the array, a
set of tiles (:meth:`Reservations.holds`); no tile is in two sets. An object's
controller may command only the tiles it holds. An object always holds the
tiles of the region it is in (while they are free); to move from region A to
region B it asks for the tiles of A and B (:meth:`Reservations.request`, the
controllers' :data:`~tilenet.control.interface.MoveGate`). The request is
granted when

1. none of those tiles is held by another object (mutual exclusion), and
2. the cooperative plan (:class:`~tilenet.cooperative.CooperativePlan`) lets it:
   every use of those tiles that the plan puts *before* this move, by another
   object, is over — that object has moved past the step where its use ends
   (or has left the array). This is the execution rule of an
   action-dependency graph (Hönig et al., IEEE RA-L 2019): with a conflict-free
   plan the order of uses on every tile is fixed, so objects that move at
   whatever speed never need the same tile at once and never wait in a
   circle.

A move that is not the plan's (the object went somewhere unplanned and its
controller replanned by itself, or it arrived after the plan was made) is
refused (``planning``) and flags :attr:`Reservations.replan_wanted`; so is
every move of an object the plan found no path for, until a later plan finds
one.

A denied request is remembered with its *blockers* (the objects holding the
tiles, or whose earlier use is not over): the *wait-for graph*.
:meth:`Reservations.deadlock` finds a cycle in it — objects each waiting for
the next — which the coordinator resolves by planning again with the cycle's
last object demoted (it then yields or reroutes). Progress along a plan is fed
in by :meth:`Reservations.entered` (each confirmed region).

Pure state, no I/O, no clock; times are passed in (loop s) only to say how
long an object waited.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Literal

from tilenet.aliases import TileIndex
from tilenet.cooperative import CooperativePlan, TileUse, TimedPath, footprint
from tilenet.regions import RegionId

__all__ = ["Decision", "Reservations", "WaitReason"]

#: Why a move was refused: ``held`` (another object holds a tile), ``order``
#: (the plan gives another object the tile first), ``planning`` (the object has
#: no route yet: it waits for the coordinator's plan), ``turn`` (one object at
#: a time, and it is another's turn: the coordinator's sequential mode).
WaitReason = Literal["held", "order", "planning", "turn"]


@dataclass(frozen=True, slots=True)
class Decision:
    """A request's answer: ``granted``; if not, ``reason`` and ``blockers``; the
    ``tiles`` asked for; ``on_plan``: the move is the plan's next one."""

    granted: bool
    tiles: frozenset[TileIndex]
    reason: WaitReason | None = None
    blockers: tuple[int, ...] = ()
    on_plan: bool = True


@dataclass(slots=True)
class _Waiting:
    current: RegionId
    nxt: RegionId
    since: float
    decision: Decision


@dataclass(slots=True)
class _Track:
    """One object's place on its plan."""

    path: TimedPath | None = None
    #: The step the object is at (its confirmed region is ``path.steps[progress]``).
    progress: int = 0
    uses: dict[TileIndex, list[TileUse]] = field(default_factory=dict)


def _advance(track: _Track, region: RegionId) -> bool:
    """Move ``track`` on to ``region`` if it is where the plan is or goes next."""
    assert track.path is not None
    steps = track.path.steps
    s = track.progress
    if steps[s] == region:
        return True
    while s < len(steps) - 1 and steps[s + 1] == steps[s]:
        s += 1
    if s < len(steps) - 1 and steps[s + 1] == region:
        track.progress = s + 1
        return True
    return False


class Reservations:
    """The tiles each object holds and the plan order; see the module docstring."""

    def __init__(self) -> None:
        self._held: dict[int, frozenset[TileIndex]] = {}
        self._owner: dict[TileIndex, int] = {}
        self._tracks: dict[int, _Track] = {}
        self._uses: dict[TileIndex, list[TileUse]] = {}
        self._waiting: dict[int, _Waiting] = {}
        self._planned = False
        self._unplanned: set[int] = set()
        self._last_conflict: dict[int, frozenset[TileIndex]] = {}
        #: Something happened that the plan did not foresee: plan again.
        self.replan_wanted = False
        #: Requests refused then granted, and requests granted off the plan.
        self.waits_resolved = 0
        #: (object, tiles it should hold but others do, those others): each time it changes.
        self.conflicts: list[tuple[int, tuple[TileIndex, ...], tuple[int, ...]]] = []

    # ------------------------------------------------------------------ objects

    @property
    def objects(self) -> tuple[int, ...]:
        return tuple(self._held)

    def holds(self, obj: int) -> frozenset[TileIndex]:
        """The tiles ``obj`` holds now."""
        return self._held.get(obj, frozenset())

    def owner(self, tile: TileIndex) -> int | None:
        return self._owner.get(tile)

    def add(self, obj: int, region: RegionId) -> frozenset[TileIndex]:
        """``obj`` stands in ``region``: it takes that region's free tiles.

        Returns the tiles it could not take (held by others: a conflict, recorded
        in :attr:`conflicts`).
        """
        self._held.setdefault(obj, frozenset())
        self._tracks.setdefault(obj, _Track())
        return self.settle(obj, footprint(region))

    def remove(self, obj: int) -> None:
        """``obj`` has left the array: it holds nothing and waits for nothing."""
        self._set(obj, frozenset())
        self._held.pop(obj, None)
        self._tracks.pop(obj, None)
        self._waiting.pop(obj, None)

    def settle(self, obj: int, tiles: frozenset[TileIndex]) -> frozenset[TileIndex]:
        """``obj`` holds exactly the free ones of ``tiles`` (its region's while it
        stays, or those of a granted move). Returns those taken by others."""
        taken = frozenset(t for t in tiles if self._owner.get(t, obj) != obj)
        self._set(obj, tiles - taken)
        if taken and self._last_conflict.get(obj) != taken:
            others = tuple(sorted({self._owner[t] for t in taken}))
            self.conflicts.append((obj, tuple(sorted(taken)), others))
            self.replan_wanted = True
        self._last_conflict[obj] = taken
        return taken

    def _set(self, obj: int, tiles: frozenset[TileIndex]) -> None:
        for t in self._held.get(obj, frozenset()) - tiles:
            if self._owner.get(t) == obj:
                del self._owner[t]
        for t in tiles:
            self._owner[t] = obj
        self._held[obj] = tiles

    # ------------------------------------------------------------------ the plan

    def set_plan(self, plan: CooperativePlan) -> None:
        """Follow ``plan`` from now on (every object at step 0 of its path)."""
        self._planned = True
        self._uses = plan.tile_uses()
        self._unplanned = set(plan.unplanned)
        for obj in self._held:
            path = plan.paths.get(obj)
            self._tracks[obj] = _Track(path, 0)
        self.replan_wanted = False

    def path_of(self, obj: int) -> TimedPath | None:
        track = self._tracks.get(obj)
        return None if track is None else track.path

    def entered(self, obj: int, region: RegionId) -> bool:
        """``obj`` confirmed ``region``: advance it along its plan. False (and
        :attr:`replan_wanted`) when the region is not the plan's next."""
        track = self._tracks.get(obj)
        if track is None or track.path is None:
            return False
        if _advance(track, region):
            return True
        track.path = None
        self.replan_wanted = True
        return False

    def _move_step(self, track: _Track, current: RegionId, nxt: RegionId) -> int | None:
        """The plan step at which ``track`` moves ``current`` → ``nxt``, or None if
        that is not its plan's next move. The controller asks for a move in the
        step it confirms ``current``, before :meth:`entered` hears of it: a
        ``current`` that is the plan's next region counts as entered."""
        if track.path is None or not _advance(track, current):
            return None
        steps = track.path.steps
        s = track.progress
        while s < len(steps) - 1 and steps[s + 1] == current:
            s += 1
        if s < len(steps) - 1 and steps[s + 1] == nxt:
            return s
        return None

    def _done_with(self, obj: int, use: TileUse) -> bool:
        """Whether ``obj`` is past its ``use`` (or gone)."""
        track = self._tracks.get(obj)
        if track is None:
            return True
        if track.path is None:
            return False
        return track.progress > use.last

    # ------------------------------------------------------------------ requests

    def request(self, obj: int, current: RegionId, nxt: RegionId, now: float) -> Decision:
        """May ``obj`` move ``current`` → ``nxt`` now? Granted: it holds both regions'
        tiles; refused: it keeps its own (see the module docstring)."""
        tiles = footprint(current, nxt)
        decision = self._decide(obj, current, nxt, tiles)
        if decision.granted:
            if obj in self._waiting:
                del self._waiting[obj]
                self.waits_resolved += 1
            self._set(obj, tiles)
            return decision
        waiting = self._waiting.get(obj)
        if waiting is None or (waiting.current, waiting.nxt) != (current, nxt):
            self._waiting[obj] = _Waiting(current, nxt, now, decision)
        else:
            waiting.decision = decision
        self.settle(obj, footprint(current))
        return decision

    def _decide(
        self, obj: int, current: RegionId, nxt: RegionId, tiles: frozenset[TileIndex]
    ) -> Decision:
        holders = sorted({o for t in tiles if (o := self._owner.get(t, obj)) != obj})
        if holders:
            return Decision(False, tiles, "held", tuple(holders))
        track = self._tracks.setdefault(obj, _Track())
        if not self._planned or obj in self._unplanned:
            return Decision(False, tiles, "planning")
        step = self._move_step(track, current, nxt)
        if step is None:
            # Not the plan's move (the object strayed, or arrived after the plan):
            # it waits for the next plan, which this asks for.
            self.replan_wanted = True
            return Decision(False, tiles, "planning", on_plan=False)
        before = self._earlier_uses(obj, tiles, step)
        if before:
            return Decision(False, tiles, "order", before)
        return Decision(True, tiles)

    def _earlier_uses(self, obj: int, tiles: Iterable[TileIndex], step: int) -> tuple[int, ...]:
        """Objects whose planned use of one of ``tiles`` comes before ``obj``'s use
        at ``step`` and is not over."""
        out: set[int] = set()
        for tile in tiles:
            uses = self._uses.get(tile, ())
            mine = next((u for u in uses if u.object_id == obj and u.first <= step <= u.last), None)
            if mine is None:
                continue
            for u in uses:
                if u is mine or u.object_id == obj:
                    continue
                if u.first < mine.first and not self._done_with(u.object_id, u):
                    out.add(u.object_id)
        return tuple(sorted(out))

    # ------------------------------------------------------------------ waiting

    def waiting(self) -> Mapping[int, Decision]:
        """The objects waiting now, with the refusal that holds them."""
        return {obj: w.decision for obj, w in self._waiting.items()}

    def waited_s(self, obj: int, now: float) -> float:
        w = self._waiting.get(obj)
        return 0.0 if w is None else now - w.since

    def stop_waiting(self, obj: int) -> None:
        """``obj`` no longer asks (it reached its target, or left the region)."""
        self._waiting.pop(obj, None)

    def deadlock(self) -> tuple[int, ...] | None:
        """A cycle of waiting objects (each waiting for the next), or None; the
        first found from the smallest id, in its waiting order."""
        graph = {obj: sorted(set(w.decision.blockers)) for obj, w in self._waiting.items()}
        done: set[int] = set()
        for start in sorted(graph):
            if start in done:
                continue
            # Iterative depth-first search; ``stack`` is the current path.
            stack: list[tuple[int, list[int]]] = [(start, list(graph[start]))]
            on_path = [start]
            while stack:
                node, todo = stack[-1]
                if not todo:
                    stack.pop()
                    on_path.pop()
                    done.add(node)
                    continue
                nxt = todo.pop(0)
                if nxt in on_path:
                    return tuple(on_path[on_path.index(nxt) :])
                if nxt in graph and nxt not in done:
                    stack.append((nxt, list(graph[nxt])))
                    on_path.append(nxt)
        return None
