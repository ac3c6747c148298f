"""Routes for several objects that never need the same tile at the same time.

Theory of operation. An object moving from region A to region B is acted on by
the tiles of A and B (the pose table's 2×2 block restricted to those two
regions); an object staying in A, by the tiles of A. That set is the object's
*footprint* at a step. Two objects may share the array as long as their
footprints never overlap — then no tile is asked to serve both, and (the gap
between two regions with no tile in common is at least D − E_W = 111 mm on the
paper's array) the objects stay apart.

Planning is **prioritised planning with a space-time reservation table**, the
*Cooperative A\\** of D. Silver, "Cooperative Pathfinding", AIIDE 2005:

* time is counted in *steps*, one region move (or one wait) each;
* objects are planned one after another in priority order; each plan is an A*
  search over (region, step) whose moves are the region graph's edges of that
  object's own :class:`~tilenet.planning.RegionPlanner` (its costs, mm) plus
  *wait* (cost :data:`WAIT_COST_MM` per step), and whose heuristic is the exact
  cost-to-go on the static graph (Silver's "true distance heuristic": the
  planner's cached shortest-path tree);
* a move or wait is allowed only if its footprint is free in the table at that
  step; a planned path reserves its footprint at every step, and an object
  that stays at its target (``parks``) reserves the target's tiles for ever
  after it arrives — the goal test asks that no later reservation of another
  object needs them;
* an object not yet planned keeps its start's tiles for the first
  :data:`ESCAPE_STEPS` steps, so an earlier one cannot route through it before
  it has had the time to step out of the way;
* objects that cannot move (tracking lost, failed) are planned first, as
  obstacles parked where they are; objects already at their target are
  planned last, so that a moving object's route may pass through a parked
  object's region — the parked one then *yields*: its plan leaves its target
  and comes back after the other has passed;
* if an object finds no path (prioritised planning is incomplete: an earlier
  object's route can wall it in) it is moved to the front and every object is
  planned again, up to ``max_orders`` orders (after Bennewitz, Burgard and
  Thrun's priority search, Robotics and Autonomous Systems 2002, in its
  simplest form). Objects still without a path are reported as unplanned.

The plan fixes only the *order* in which objects use each tile, not the times
(real moves take 1–10 s, not one step). The coordinator enforces that order at
run time (:mod:`tilenet.coordinator.reservations`), as W. Hönig et al.,
"Persistent and Robust Execution of MAPF Schedules in Warehouses" (IEEE RA-L
2019) execute a plan through its action-dependency graph: an object may start
a move only when every earlier use of the move's tiles by another object is
over. A plan free of conflicts then runs free of conflicts and deadlocks
whatever the speeds.

What the search does not guarantee: optimality of the joint plan (it is
prioritised), and a plan when the horizon (``horizon`` steps) is too short.
Everything is pure and deterministic: ties are broken by insertion order.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

from tilenet.aliases import TileIndex
from tilenet.planning import RegionPlanner
from tilenet.regions import RegionId

__all__ = [
    "WAIT_COST_MM",
    "Agent",
    "CooperativePlan",
    "Resolution",
    "SpaceTimeTable",
    "TileUse",
    "TimedPath",
    "footprint",
    "plan_cooperative",
]

#: The cost of one step of waiting, in the planners' unit (mm): about one
#: region move on the paper's array (tile centre to strip centre, (D + E_W)/4·2
#: = 130.5 mm), so waiting is never free but a long detour costs more.
WAIT_COST_MM = 130.5
#: Steps during which an object not yet planned keeps its start's tiles: enough
#: to leave a centre's four tiles (centre → strip → tile → strip).
ESCAPE_STEPS = 3
#: A step after every reservation ends stands for all later steps.
_FOREVER = math.inf

#: How a plan differs from the object's own shortest path: ``none`` (it is the
#: shortest path, at once), ``wait`` (the same regions, but it waits for others),
#: ``reroute`` (a costlier way round), ``yield`` (it steps aside and comes back,
#: or leaves its target, to make way).
Resolution = Literal["none", "wait", "reroute", "yield"]


def footprint(current: RegionId, nxt: RegionId | None = None) -> frozenset[TileIndex]:
    """The tiles acting on an object in ``current`` (moving into ``nxt`` if given)."""
    if nxt is None or nxt == current:
        return frozenset(current.tiles)
    return frozenset(current.tiles) | frozenset(nxt.tiles)


@dataclass(frozen=True, slots=True)
class Agent:
    """One object to plan for: its ``object_id``, ``start`` and ``goal`` regions,
    the ``planner`` with its own costs; ``parks`` (stays at the goal after
    arriving; else it leaves the array there); ``movable`` (False: an obstacle
    where it is); ``release``: the first step at which it may leave its start."""

    object_id: int
    start: RegionId
    goal: RegionId
    planner: RegionPlanner
    parks: bool = True
    movable: bool = True
    release: int = 0


@dataclass(frozen=True, slots=True)
class TimedPath:
    """Where an object is at every step: ``steps[t]`` for t = 0 … arrival.

    ``cost`` is the A* cost (mm: moves by the object's weights, plus waits);
    ``shortest`` the cost of its own static shortest path; ``resolution`` how the
    plan departs from that path (:data:`Resolution`).
    """

    object_id: int
    steps: tuple[RegionId, ...]
    cost: float
    shortest: float
    parks: bool
    resolution: Resolution

    @property
    def arrival(self) -> int:
        return len(self.steps) - 1

    @property
    def regions(self) -> tuple[RegionId, ...]:
        """The path without its waits: what the object's controller follows."""
        out: list[RegionId] = []
        for r in self.steps:
            if not out or out[-1] != r:
                out.append(r)
        return tuple(out)

    @property
    def waits(self) -> int:
        return sum(1 for a, b in itertools.pairwise(self.steps) if a == b)

    def footprint_at(self, t: int) -> frozenset[TileIndex]:
        """The tiles acting on the object during step ``t`` (t ≥ arrival: its goal's
        when it parks, none after it has left)."""
        if t < self.arrival:
            return footprint(self.steps[t], self.steps[t + 1])
        if self.parks or t == self.arrival:
            return footprint(self.steps[-1])
        return frozenset()


@dataclass(frozen=True, slots=True)
class TileUse:
    """Object ``object_id`` uses a tile from step ``first`` to ``last`` (inclusive;
    ``inf`` when it parks there)."""

    object_id: int
    first: int
    last: float


@dataclass(frozen=True, slots=True)
class CooperativePlan:
    """The paths found, in the ``order`` they were planned (the priority order that
    worked, after ``attempts`` orders); ``unplanned`` maps an object with no path
    to why."""

    paths: Mapping[int, TimedPath]
    order: tuple[int, ...]
    attempts: int
    unplanned: Mapping[int, str] = field(default_factory=dict)

    def tile_uses(self) -> dict[TileIndex, list[TileUse]]:
        """Every tile's uses in step order (the order the coordinator enforces)."""
        uses: dict[TileIndex, list[TileUse]] = {}
        for path in self.paths.values():
            for tile, first, last in _intervals(path):
                uses.setdefault(tile, []).append(TileUse(path.object_id, first, last))
        for lst in uses.values():
            lst.sort(key=lambda u: (u.first, u.object_id))
        return uses

    @property
    def conflicts_resolved(self) -> int:
        """Objects whose plan had to wait, reroute or yield for the others."""
        return sum(1 for p in self.paths.values() if p.resolution != "none")


def _intervals(path: TimedPath) -> list[tuple[TileIndex, int, float]]:
    """(tile, first step, last step) of each stretch of steps the path uses a tile;
    the goal's last stretch lasts for ever when the object parks there."""
    out: list[tuple[TileIndex, int, float]] = []
    open_at: dict[TileIndex, int] = {}
    for t in range(path.arrival + 1):
        now = path.footprint_at(t)
        for tile in sorted(open_at.keys() - now):
            out.append((tile, open_at.pop(tile), t - 1))
        for tile in sorted(now - open_at.keys()):
            open_at[tile] = t
    end = _FOREVER if path.parks else float(path.arrival)
    out.extend((tile, first, end) for tile, first in sorted(open_at.items()))
    return out


class SpaceTimeTable:
    """Which object holds each tile at each step (Silver's reservation table), and
    the tiles held for ever from a step on (objects parked at their goals)."""

    def __init__(self) -> None:
        self._at: dict[tuple[TileIndex, int], int] = {}
        self._parked: dict[TileIndex, tuple[int, int]] = {}
        self._last: dict[TileIndex, int] = {}
        #: The last step with a finite reservation (later steps are all alike).
        self.horizon_end = -1

    def free(self, tiles: Iterable[TileIndex], t: int, me: int) -> bool:
        """Whether every tile is free (or ``me``'s) during step ``t``."""
        for tile in tiles:
            who = self._at.get((tile, t))
            if who is not None and who != me:
                return False
            parked = self._parked.get(tile)
            if parked is not None and parked[0] != me and parked[1] <= t:
                return False
        return True

    def free_from(self, tiles: Iterable[TileIndex], t: int, me: int) -> bool:
        """Whether every tile stays free of others from step ``t`` on, for ever."""
        for tile in tiles:
            parked = self._parked.get(tile)
            if parked is not None and parked[0] != me:
                return False
            # Someone holds it at a later step (it may be me: check each).
            if self._last.get(tile, -1) >= t and any(
                self._at.get((tile, s)) not in (None, me) for s in range(t, self._last[tile] + 1)
            ):
                return False
        return True

    def parked_on(self, tiles: Iterable[TileIndex], me: int) -> list[int]:
        """The other objects parked for ever on any of ``tiles``."""
        return sorted({p[0] for t in tiles if (p := self._parked.get(t)) and p[0] != me})

    def hold_start(self, tiles: Iterable[TileIndex], me: int, steps: int) -> None:
        """``me`` stands on ``tiles`` during steps 0 … ``steps`` (until it is planned)."""
        for tile in tiles:
            for t in range(steps + 1):
                self._at.setdefault((tile, t), me)
            self._last[tile] = max(self._last.get(tile, -1), steps)
        self.horizon_end = max(self.horizon_end, steps)

    def drop_start(self, tiles: Iterable[TileIndex], me: int, steps: int) -> None:
        """Undo :meth:`hold_start` (``me`` is being planned: its path says where it is)."""
        for tile in tiles:
            for t in range(steps + 1):
                if self._at.get((tile, t)) == me:
                    del self._at[(tile, t)]

    def reserve(self, path: TimedPath) -> None:
        me = path.object_id
        for t in range(path.arrival + (0 if path.parks else 1)):
            for tile in path.footprint_at(t):
                self._at[(tile, t)] = me
                self._last[tile] = max(self._last.get(tile, -1), t)
        self.horizon_end = max(self.horizon_end, path.arrival)
        if path.parks:
            for tile in footprint(path.steps[-1]):
                self._parked[tile] = (me, path.arrival)


def plan_cooperative(
    agents: Sequence[Agent],
    *,
    horizon: int | None = None,
    max_orders: int | None = None,
    wait_cost: float = WAIT_COST_MM,
    sequential: bool = False,
) -> CooperativePlan:
    """Plan every agent (see the module docstring); agents are given in priority order.

    ``horizon``: the most steps a path may take (default: twice the number of
    regions); ``max_orders``: priority orders tried (default K² + 1 for K agents);
    ``sequential``: each moving agent may leave its start only once the one
    planned before it has arrived (one object at a time, the baseline).
    """
    if not agents:
        return CooperativePlan({}, (), 0)
    ids = [a.object_id for a in agents]
    if len(set(ids)) != len(ids):
        raise ValueError(f"object ids must be unique, got {ids}")
    n_regions = len(agents[0].planner.partition)
    steps_max = horizon if horizon is not None else 2 * n_regions
    tries = max_orders if max_orders is not None else len(agents) ** 2 + 1
    by_id = {a.object_id: a for a in agents}
    fixed = [a.object_id for a in agents if not a.movable]
    moving = [a.object_id for a in agents if a.movable and a.start != a.goal]
    parked = [a.object_id for a in agents if a.movable and a.start == a.goal]
    order = fixed + moving + parked
    best: CooperativePlan | None = None
    seen: set[tuple[int, ...]] = set()
    for attempt in range(1, tries + 1):
        seen.add(tuple(order))
        plan = _plan_in_order(
            [by_id[i] for i in order], steps_max, wait_cost, attempt, sequential=sequential
        )
        if best is None or len(plan.paths) > len(best.paths):
            best = plan
        if not plan.unplanned:
            return plan
        # Promote the first failure (behind the obstacles) and try again.
        failed = next(i for i in order if i in plan.unplanned)
        if failed in fixed:
            break
        rest = [i for i in order if i not in fixed and i != failed]
        nxt = [*fixed, failed, *rest]
        if tuple(nxt) in seen:
            break
        order = nxt
    assert best is not None
    return best


def _plan_in_order(
    agents: Sequence[Agent], steps_max: int, wait_cost: float, attempt: int, *, sequential: bool
) -> CooperativePlan:
    table = SpaceTimeTable()
    for a in agents:
        # Every object holds its start for the first few steps: an earlier-planned
        # object may not route through where a later one stands before that one
        # has had the steps to get out of the way.
        table.hold_start(a.start.tiles, a.object_id, ESCAPE_STEPS)
    paths: dict[int, TimedPath] = {}
    unplanned: dict[int, str] = {}
    previous_arrival = 0
    for a in agents:
        table.drop_start(a.start.tiles, a.object_id, ESCAPE_STEPS)
        if sequential and a.movable and a.start != a.goal:
            a = replace(a, release=max(a.release, previous_arrival))
        if not a.movable:
            path = TimedPath(a.object_id, (a.start,), 0.0, 0.0, True, "none")
        else:
            found = _search(a, table, steps_max, wait_cost)
            if isinstance(found, str):
                unplanned[a.object_id] = found
                # Stay where it is, in everyone's way, so the others plan around it.
                path = TimedPath(a.object_id, (a.start,), 0.0, 0.0, True, "wait")
                table.reserve(path)
                continue
            path = found
            if a.start != a.goal:
                previous_arrival = path.arrival
        table.reserve(path)
        paths[a.object_id] = path
    return CooperativePlan(paths, tuple(a.object_id for a in agents), attempt, unplanned)


def _search(a: Agent, table: SpaceTimeTable, steps_max: int, wait_cost: float) -> TimedPath | str:
    """A* over (region, step); the path, or why there is none.

    After the last finite reservation (and the release step) every step is
    alike, so states are closed on (region, min(step, that step + 1)).
    """
    planner = a.planner
    tree = planner.tree(a.goal)
    if not tree.reaches(a.start):
        return f"no path from {a.start} to {a.goal} on the region graph"
    h = tree.cost
    goal_tiles = footprint(a.goal)
    me = a.object_id
    static_from = max(table.horizon_end, a.release) + 1
    tie = itertools.count()
    Node = tuple[RegionId, int]
    # (f, h, tie, g, node, parent)
    frontier: list[tuple[float, float, int, float, Node, Node | None]] = [
        (h[a.start], h[a.start], next(tie), 0.0, (a.start, 0), None)
    ]
    came: dict[Node, Node | None] = {}
    closed: set[Node] = set()
    while frontier:
        _f, _h, _, g, node, parent = heapq.heappop(frontier)
        u, t = node
        key = (u, min(t, static_from))
        if key in closed:
            continue
        closed.add(key)
        came[node] = parent
        if u == a.goal and t >= a.release and _may_stop(table, goal_tiles, t, me, a.parks):
            return _timed_path(a, came, node, g, h[a.start])
        if t >= steps_max:
            continue
        for v, w in _moves(a, u, t, wait_cost):
            if (v, min(t + 1, static_from)) in closed or not table.free(footprint(u, v), t, me):
                continue
            heapq.heappush(frontier, (g + w + h[v], h[v], next(tie), g + w, (v, t + 1), node))
    parked = table.parked_on(goal_tiles, me)
    if parked:
        return f"its target {a.goal} is taken for ever by object(s) {parked}"
    return (
        f"no conflict-free path within {steps_max} steps "
        "(the routes and places of the objects planned before it block it)"
    )


def _moves(a: Agent, u: RegionId, t: int, wait_cost: float) -> list[tuple[RegionId, float]]:
    """Wait, or (from the release step on) step into an enterable edge neighbour."""
    out = [(u, wait_cost)]
    if t >= a.release:
        planner = a.planner
        for v in planner.partition.neighbours(u):
            w = planner.edge_weight(u, v)
            if math.isfinite(w):
                out.append((v, w))
    return out


def _may_stop(
    table: SpaceTimeTable, goal_tiles: frozenset[TileIndex], t: int, me: int, parks: bool
) -> bool:
    if parks:
        return table.free_from(goal_tiles, t, me)
    return table.free(goal_tiles, t, me)


def _timed_path(
    a: Agent,
    came: Mapping[tuple[RegionId, int], tuple[RegionId, int] | None],
    end: tuple[RegionId, int],
    cost: float,
    shortest: float,
) -> TimedPath:
    steps: list[RegionId] = []
    node: tuple[RegionId, int] | None = end
    while node is not None:
        steps.append(node[0])
        node = came[node]
    steps.reverse()
    return TimedPath(
        a.object_id, tuple(steps), cost, shortest, a.parks, _resolution(a, steps, shortest)
    )


def _resolution(a: Agent, steps: Sequence[RegionId], shortest: float) -> Resolution:
    regions = [r for i, r in enumerate(steps) if i == 0 or steps[i - 1] != r]
    if len(set(regions)) < len(regions):
        return "yield"  # out and back: it made way
    moved = sum(a.planner.edge_weight(u, v) for u, v in itertools.pairwise(regions))
    if moved > shortest + 1e-6:
        return "reroute"
    if any(steps[t] == steps[t + 1] for t in range(a.release, len(steps) - 1)):
        return "wait"
    return "none"
