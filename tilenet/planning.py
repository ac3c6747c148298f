"""Path planning over surface regions: a weighted region graph and Dijkstra.

Theory of operation (paper, "Regions and Path Planning"):

* The graph is a :class:`networkx.DiGraph` with one node per region of a
  :class:`~tilenet.regions.RegionPartition` and an edge each way between regions
  that share an edge: TILE ↔ INTER_TILE and INTER_TILE ↔ CENTRE. There are no
  TILE ↔ CENTRE (or strip ↔ strip) edges: those regions meet only at a corner,
  and objects cross between them through the material, as in the paper.
* Edge ``u → v`` costs ``distance(centre u, centre v) · transition[kind u → kind v]
  · region[v]`` (mm): the default is the centre-to-centre distance; a transition
  multiplier makes one direction dearer than the other (the paper discourages
  CENTRE → TILE, which here is the CENTRE → INTER_TILE step); a region
  multiplier makes entering one region dearer. A *blocked* region (e.g. one a
  dead tile acts on) loses its incoming edges: it cannot be entered, but an
  object already in it can still be planned out of it.
* Replanning is a lookup. For each target the planner runs Dijkstra once on the
  reversed graph, from the target, and caches the shortest-path tree (next hop
  and cost to go, for every region). The path from any region is then a walk of
  next hops. The cache is dropped whenever weights or blocked regions change
  (``version`` counts those changes).
* :class:`Route` is the sans-I/O follower the controller uses: feed it each
  confirmed region entry, it says the next region and whether that was a replan.

Ties (equal-cost paths are common: every edge of a uniform array is D/2 long)
are broken by graph insertion order, which is the partition's lattice order, so
plans are the same on every run.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Literal

import networkx as nx
from pydantic import BaseModel, ConfigDict, Field, field_validator

from tilenet.geometry import read_toml, validate_config
from tilenet.pose_table import Transition
from tilenet.regions import RegionError, RegionId, RegionKind, RegionPartition

__all__ = [
    "ImposedPathError",
    "NoPathError",
    "Plan",
    "PlanningWeights",
    "RegionPlanner",
    "Route",
    "RouteUpdate",
    "ShortestPathTree",
    "TransitionWeights",
    "load_planning_weights",
    "transition_of",
]

_KIND_TO_TRANSITION: dict[tuple[RegionKind, RegionKind], Transition] = {
    (RegionKind.TILE, RegionKind.INTER_TILE): Transition.TILE_TO_INTER_TILE,
    (RegionKind.INTER_TILE, RegionKind.TILE): Transition.INTER_TILE_TO_TILE,
    (RegionKind.INTER_TILE, RegionKind.CENTRE): Transition.INTER_TILE_TO_CENTRE,
    (RegionKind.CENTRE, RegionKind.INTER_TILE): Transition.CENTRE_TO_INTER_TILE,
}


def transition_of(current: RegionKind, nxt: RegionKind) -> Transition | None:
    """The pose-table row for a kind pair, or ``None`` if no such move exists."""
    return _KIND_TO_TRANSITION.get((current, nxt))


class NoPathError(RegionError):
    """No path from ``start`` to ``target`` (blocked regions cut it off, or the
    target itself is blocked: ``target_blocked``)."""

    def __init__(self, start: RegionId, target: RegionId, *, target_blocked: bool) -> None:
        self.start = start
        self.target = target
        self.target_blocked = target_blocked
        why = "the target region is blocked" if target_blocked else "blocked regions cut it off"
        super().__init__(f"no path from {start} to {target}: {why}")


class ImposedPathError(RegionError):
    """A path handed to :meth:`Route.impose` that the object cannot follow: ``path``
    is what arrived, ``expected`` what it must be."""

    def __init__(self, path: Sequence[RegionId], expected: str) -> None:
        self.path = tuple(path)
        self.expected = expected
        names = " → ".join(str(r) for r in path) or "(empty)"
        super().__init__(f"cannot follow path {names}: expected {expected}")


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class TransitionWeights(_Model):
    """Cost multiplier per move kind (dimensionless, > 0); directed, so the two
    directions of one boundary may differ."""

    tile_to_inter_tile: float = Field(1.0, gt=0, allow_inf_nan=False)
    inter_tile_to_tile: float = Field(1.0, gt=0, allow_inf_nan=False)
    inter_tile_to_centre: float = Field(1.0, gt=0, allow_inf_nan=False)
    centre_to_inter_tile: float = Field(1.0, gt=0, allow_inf_nan=False)

    def of(self, transition: Transition) -> float:
        value: float = getattr(self, transition.value)
        return value


class PlanningWeights(_Model):
    """What a user's config says about path costs.

    TOML form::

        blocked = ["TILE(1,1)"]          # regions never entered

        [transition]                     # multipliers per move kind
        centre_to_inter_tile = 2.0

        [region]                         # multipliers on entering a region
        "INTER_TILE((0,0),(0,1))" = 3.0
    """

    transition: TransitionWeights = Field(default_factory=TransitionWeights)
    region: dict[str, float] = Field(default_factory=dict)
    blocked: tuple[str, ...] = ()

    @field_validator("region")
    @classmethod
    def _region_entries(cls, value: dict[str, float]) -> dict[str, float]:
        for key, m in value.items():
            RegionId.parse(key)
            if not (math.isfinite(m) and m > 0):
                raise ValueError(f"region multiplier for {key} must be finite and > 0, got {m}")
        return value

    @field_validator("blocked")
    @classmethod
    def _blocked_entries(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for key in value:
            RegionId.parse(key)
        return value

    def region_multipliers(self) -> dict[RegionId, float]:
        return {RegionId.parse(k): m for k, m in self.region.items()}

    def blocked_regions(self) -> frozenset[RegionId]:
        return frozenset(RegionId.parse(k) for k in self.blocked)


def load_planning_weights(path: str | Path) -> PlanningWeights:
    """Read :class:`PlanningWeights` from TOML; raises :class:`ConfigError`."""
    return validate_config(PlanningWeights, read_toml(path), str(path))


@dataclass(frozen=True, slots=True)
class Plan:
    """A path of regions from the current one to the target, and its cost (mm,
    weighted). ``next`` is the region to move into, ``None`` once at the target."""

    path: tuple[RegionId, ...]
    cost: float

    @property
    def current(self) -> RegionId:
        return self.path[0]

    @property
    def target(self) -> RegionId:
        return self.path[-1]

    @property
    def next(self) -> RegionId | None:
        return self.path[1] if len(self.path) > 1 else None


@dataclass(frozen=True, slots=True)
class ShortestPathTree:
    """Every region's next hop and cost-to-go toward one ``target`` (a cache entry)."""

    target: RegionId
    next_hop: Mapping[RegionId, RegionId]
    cost: Mapping[RegionId, float]
    blocked: frozenset[RegionId]

    def reaches(self, region: RegionId) -> bool:
        return region in self.cost

    def plan_from(self, region: RegionId) -> Plan:
        """The path from ``region``; raises :class:`NoPathError` if it cannot reach."""
        try:
            cost = self.cost[region]
        except KeyError:
            raise NoPathError(
                region, self.target, target_blocked=self.target in self.blocked
            ) from None
        path = [region]
        hop = self.next_hop
        while path[-1] != self.target:
            path.append(hop[path[-1]])
        return Plan(tuple(path), cost)


class RegionPlanner:
    """Weighted region graph of one array, with cached shortest-path trees.

    ``weights`` come from :class:`PlanningWeights`; regions listed as blocked
    there and those passed to :meth:`set_blocked` / :meth:`set_dead_tiles` are
    combined. Region ids in the weights must exist on the array
    (:class:`~tilenet.regions.UnknownRegionError` otherwise).
    """

    def __init__(
        self,
        partition: RegionPartition,
        weights: PlanningWeights | None = None,
        *,
        cache_size: int = 32,
    ) -> None:
        self.partition = partition
        self._cache_size = cache_size
        self._trees: OrderedDict[RegionId, ShortestPathTree] = OrderedDict()
        self._extra_blocked: frozenset[RegionId] = frozenset()
        self.version = 0
        self.graph = nx.DiGraph()
        for rid in partition:
            self.graph.add_node(rid, kind=rid.kind)
        for rid in partition:
            for n in partition.neighbours(rid):
                self.graph.add_edge(rid, n)
        self._weights = PlanningWeights()
        self.set_weights(weights or PlanningWeights())

    # -- configuration ------------------------------------------------------------------

    @property
    def weights(self) -> PlanningWeights:
        return self._weights

    @property
    def blocked(self) -> frozenset[RegionId]:
        """Regions that may not be entered (config ∪ :meth:`set_blocked`)."""
        return self._weights.blocked_regions() | self._extra_blocked

    def set_weights(self, weights: PlanningWeights) -> None:
        """Replace the weights; drops every cached tree."""
        for rid in (*weights.region_multipliers(), *weights.blocked_regions()):
            self.partition.region(rid)
        self._weights = weights
        self._reweigh()

    def set_blocked(self, regions: Iterable[RegionId]) -> None:
        """Replace the run-time blocked set (on top of the config's); drops the cache."""
        extra = frozenset(regions)
        for rid in extra:
            self.partition.region(rid)
        self._extra_blocked = extra
        self._reweigh()

    def set_dead_tiles(self, tiles: Iterable[tuple[int, int]]) -> frozenset[RegionId]:
        """Block every region a dead tile acts on (its TILE, strips and centres).

        Returns the regions blocked at run time.
        """
        regions = self.partition.regions_touching(tiles)
        self.set_blocked(regions)
        return regions

    def _reweigh(self) -> None:
        w = self._weights
        region_m = w.region_multipliers()
        blocked = self.blocked
        centres = {rid: self.partition.region(rid).centre for rid in self.partition}
        for u, v, data in self.graph.edges(data=True):
            (ux, uy), (vx, vy) = centres[u], centres[v]
            transition = _KIND_TO_TRANSITION[(u.kind, v.kind)]
            data["weight"] = (
                math.hypot(vx - ux, vy - uy) * w.transition.of(transition) * region_m.get(v, 1.0)
            )
            data["transition"] = transition
            data["enabled"] = v not in blocked
        self._trees.clear()
        self.version += 1

    def edge_weight(self, u: RegionId, v: RegionId) -> float:
        """Cost of the move u → v (mm, weighted); ``inf`` if v is blocked or not adjacent."""
        data = self.graph.get_edge_data(u, v)
        if data is None or not data["enabled"]:
            return math.inf
        weight: float = data["weight"]
        return weight

    # -- planning -----------------------------------------------------------------------

    def _weight_fn(self, u: RegionId, v: RegionId, data: dict[str, object]) -> float | None:
        # networkx treats None as a hidden edge; blocked regions are never entered.
        if not data["enabled"]:
            return None
        weight = data["weight"]
        assert isinstance(weight, float)
        return weight

    def tree(self, target: RegionId) -> ShortestPathTree:
        """The cached shortest-path tree toward ``target`` (computed on first use)."""
        tree = self._trees.get(target)
        if tree is not None:
            self._trees.move_to_end(target)
            return tree
        self.partition.region(target)
        blocked = self.blocked
        if target in blocked:
            tree = ShortestPathTree(target, {}, {}, blocked)
        else:
            reverse = self.graph.reverse(copy=False)

            def rev_weight(a: RegionId, b: RegionId, data: dict[str, object]) -> float | None:
                # In the reversed graph the edge a → b is the real move b → a.
                return self._weight_fn(b, a, data)

            pred, cost = nx.dijkstra_predecessor_and_distance(reverse, target, weight=rev_weight)
            next_hop = {rid: preds[0] for rid, preds in pred.items() if preds}
            tree = ShortestPathTree(target, next_hop, cost, blocked)
        self._trees[target] = tree
        if len(self._trees) > self._cache_size:
            self._trees.popitem(last=False)
        return tree

    def plan(self, current: RegionId, target: RegionId) -> Plan:
        """Path from ``current`` to ``target`` from the cached tree (a lookup after
        the first call for that target). Raises :class:`NoPathError`."""
        self.partition.region(current)
        return self.tree(target).plan_from(current)

    def next_region(self, current: RegionId, target: RegionId) -> RegionId | None:
        """The region to move into next (``None`` when ``current`` is the target)."""
        self.partition.region(current)
        tree = self.tree(target)
        if current == target:
            return None
        if current not in tree.next_hop:
            raise NoPathError(current, target, target_blocked=target in tree.blocked)
        return tree.next_hop[current]

    def plan_uncached(self, current: RegionId, target: RegionId) -> Plan:
        """A fresh single-pair Dijkstra (no cache); the reference for :meth:`plan`."""
        self.partition.region(current)
        self.partition.region(target)
        try:
            cost, path = nx.single_source_dijkstra(
                self.graph, current, target, weight=self._weight_fn
            )
        except nx.NetworkXNoPath:
            raise NoPathError(current, target, target_blocked=target in self.blocked) from None
        return Plan(tuple(path), float(cost))

    @property
    def cached_targets(self) -> tuple[RegionId, ...]:
        return tuple(self._trees)

    def clear_cache(self) -> None:
        """Drop every cached tree (weights are unchanged; ``version`` is not bumped)."""
        self._trees.clear()


@dataclass(frozen=True, slots=True)
class RouteUpdate:
    """What a region entry did to the route: the plan now in force and why."""

    plan: Plan
    replanned: bool
    reason: Literal["same region", "as planned", "unexpected region", "weights changed"]


class Route:
    """Follows a plan to one target region, replanning on unexpected entries.

    Sans-I/O: the controller calls :meth:`enter` with each *confirmed* region
    entry (after its dwell time) and reads :attr:`plan`. A replan is a lookup in
    the planner's cached tree. A path chosen elsewhere (the coordinator's
    cooperative planner, :mod:`tilenet.cooperative`) can be :meth:`imposed
    <impose>`: it is then followed entry by entry until the object goes
    somewhere else or the weights change, when the route falls back to the
    shortest path (a replan).
    """

    def __init__(self, planner: RegionPlanner, start: RegionId, target: RegionId) -> None:
        self.planner = planner
        self.target = target
        self.plan = planner.plan(start, target)
        self._version = planner.version
        self.replans = 0
        #: The plan in force was imposed (not the planner's shortest path).
        self.imposed = False

    def impose(self, path: Sequence[RegionId]) -> Plan:
        """Follow ``path`` instead of the shortest path: it must start at the current
        region, end at the target, and step only into enterable edge neighbours
        (it may come back on itself, e.g. to make way for another object).
        Raises :class:`ImposedPathError`."""
        p = tuple(path)
        if not p or p[0] != self.plan.current or p[-1] != self.target:
            raise ImposedPathError(p, f"a path from {self.plan.current} to {self.target}")
        self.plan = Plan(p, self._path_cost(p))
        self._version = self.planner.version
        self.imposed = True
        return self.plan

    def _path_cost(self, path: tuple[RegionId, ...]) -> float:
        cost = 0.0
        for u, v in pairwise(path):
            w = self.planner.edge_weight(u, v)
            if not math.isfinite(w):
                raise ImposedPathError(
                    path, f"steps into edge neighbours that may be entered, not {u} → {v}"
                )
            cost += w
        return cost

    @property
    def current(self) -> RegionId:
        return self.plan.current

    @property
    def next(self) -> RegionId | None:
        return self.plan.next

    @property
    def arrived(self) -> bool:
        return self.plan.next is None

    def enter(self, region: RegionId) -> RouteUpdate:
        """Record that the object is now in ``region``; raises :class:`NoPathError`."""
        stale = self.planner.version != self._version
        if region == self.plan.current and not stale:
            return RouteUpdate(self.plan, False, "same region")
        expected = region == self.plan.next
        if self.imposed and expected and not stale:
            rest = self.plan.path[1:]
            self.plan = Plan(rest, self._path_cost(rest))
            return RouteUpdate(self.plan, False, "as planned")
        self.imposed = False
        self.plan = self.planner.plan(region, self.target)
        self._version = self.planner.version
        if expected and not stale:
            return RouteUpdate(self.plan, False, "as planned")
        self.replans += 1
        return RouteUpdate(self.plan, True, "weights changed" if stale else "unexpected region")

    def refresh(self) -> RouteUpdate:
        """Re-read the plan after weights or blocked regions changed."""
        return self.enter(self.plan.current)
