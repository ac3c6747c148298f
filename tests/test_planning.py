"""Region graph, Dijkstra plans, weights, blocked regions and replanning."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.geometry import ArrayGeometry, ConfigError
from tilenet.planning import (
    NoPathError,
    PlanningWeights,
    RegionPlanner,
    Route,
    TransitionWeights,
    load_planning_weights,
)
from tilenet.regions import RegionId, RegionKind, RegionPartition, UnknownRegionError

T = RegionId.tile
S = RegionId.inter_tile
C = RegionId.centre
HALF_PITCH = 261.0 / 2


def planner(rows: int = 2, cols: int = 2, weights: PlanningWeights | None = None) -> RegionPlanner:
    return RegionPlanner(RegionPartition(ArrayGeometry(rows=rows, cols=cols)), weights)


def assert_valid_path(pl: RegionPlanner, path: tuple[RegionId, ...]) -> None:
    for a, b in itertools.pairwise(path):
        assert a.is_adjacent(b), (a, b)
        assert b not in pl.blocked, b


def test_graph_edges_are_tile_strip_and_strip_centre_only() -> None:
    pl = planner(3, 3)
    g = pl.graph
    assert g.number_of_nodes() == 25
    kinds = {(u.kind, v.kind) for u, v in g.edges}
    assert kinds == {
        (RegionKind.TILE, RegionKind.INTER_TILE),
        (RegionKind.INTER_TILE, RegionKind.TILE),
        (RegionKind.INTER_TILE, RegionKind.CENTRE),
        (RegionKind.CENTRE, RegionKind.INTER_TILE),
    }
    # 5×5 lattice: 2·5·4 undirected adjacencies, both directions
    assert g.number_of_edges() == 2 * 40
    assert not g.has_edge(T(0, 0), C(0, 0))


def test_default_weights_are_centre_distances() -> None:
    pl = planner()
    for u, v in pl.graph.edges:
        assert pl.edge_weight(u, v) == pytest.approx(HALF_PITCH)
    assert pl.edge_weight(T(0, 0), C(0, 0)) == math.inf


def test_plan_across_2x2() -> None:
    pl = planner()
    plan = pl.plan(T(0, 0), T(1, 1))
    assert plan.current == T(0, 0)
    assert plan.target == T(1, 1)
    assert plan.cost == pytest.approx(4 * HALF_PITCH)
    assert len(plan.path) == 5
    assert_valid_path(pl, plan.path)
    assert plan.next == plan.path[1]
    at_target = pl.plan(T(1, 1), T(1, 1))
    assert at_target.path == (T(1, 1),)
    assert at_target.next is None
    assert pl.next_region(T(1, 1), T(1, 1)) is None


def test_cached_and_uncached_costs_agree_on_every_pair() -> None:
    pl = planner(3, 3, PlanningWeights(transition=TransitionWeights(centre_to_inter_tile=2.5)))
    ids = list(pl.partition)
    for target in ids:
        for start in ids:
            cached = pl.plan(start, target)
            fresh = pl.plan_uncached(start, target)
            assert cached.cost == pytest.approx(fresh.cost)
            steps = itertools.pairwise(cached.path)
            assert sum(pl.edge_weight(a, b) for a, b in steps) == pytest.approx(cached.cost)


@settings(max_examples=25)
@given(
    w=st.lists(st.floats(0.2, 5.0), min_size=4, max_size=4),
    rows=st.integers(1, 4),
    cols=st.integers(1, 4),
    data=st.data(),
)
def test_cached_tree_is_optimal_for_random_weights(
    w: list[float], rows: int, cols: int, data: Any
) -> None:
    weights = PlanningWeights(
        transition=TransitionWeights(
            tile_to_inter_tile=w[0],
            inter_tile_to_tile=w[1],
            inter_tile_to_centre=w[2],
            centre_to_inter_tile=w[3],
        )
    )
    pl = planner(rows, cols, weights)
    ids = list(pl.partition)
    start = data.draw(st.sampled_from(ids))
    target = data.draw(st.sampled_from(ids))
    plan = pl.plan(start, target)
    ref = nx.dijkstra_path_length(
        pl.graph, start, target, weight=lambda u, v, d: pl.edge_weight(u, v)
    )
    assert plan.cost == pytest.approx(ref)
    assert plan.path[0] == start
    assert plan.path[-1] == target
    assert_valid_path(pl, plan.path)


def test_transition_weight_is_directed() -> None:
    weights = PlanningWeights(transition=TransitionWeights(centre_to_inter_tile=5.0))
    pl = planner(weights=weights)
    north, south = S((0, 0), (0, 1)), S((1, 0), (1, 1))
    assert pl.edge_weight(C(0, 0), north) == pytest.approx(5 * HALF_PITCH)
    assert pl.edge_weight(north, C(0, 0)) == pytest.approx(HALF_PITCH)
    # default: straight through the centre; discouraged: round by the tiles
    assert C(0, 0) in planner().plan(north, south).path
    plan = pl.plan(north, south)
    assert C(0, 0) not in plan.path
    assert plan.cost == pytest.approx(4 * HALF_PITCH)


def test_region_multiplier_steers_around_a_region() -> None:
    pl = planner(weights=PlanningWeights(region={"TILE(0,1)": 3.0}))
    plan = pl.plan(T(0, 0), T(1, 1))
    assert T(0, 1) not in plan.path
    assert plan.cost == pytest.approx(4 * HALF_PITCH)
    assert pl.edge_weight(S((0, 0), (0, 1)), T(0, 1)) == pytest.approx(3 * HALF_PITCH)
    assert pl.edge_weight(T(0, 1), S((0, 0), (0, 1))) == pytest.approx(HALF_PITCH)


def test_dead_tile_blocks_its_regions_and_plans_around() -> None:
    pl = planner()
    blocked = pl.set_dead_tiles([(0, 1)])
    assert blocked == {T(0, 1), S((0, 0), (0, 1)), S((0, 1), (1, 1)), C(0, 0)}
    plan = pl.plan(T(0, 0), T(1, 1))
    assert plan.path == (T(0, 0), S((0, 0), (1, 0)), T(1, 0), S((1, 0), (1, 1)), T(1, 1))
    # an object sitting on a blocked region can still be planned out of it
    out = pl.plan(C(0, 0), T(1, 0))
    assert out.path[0] == C(0, 0)
    assert_valid_path(pl, out.path)
    with pytest.raises(NoPathError) as info:
        pl.plan(T(0, 0), T(0, 1))
    assert info.value.target_blocked
    assert info.value.target == T(0, 1)


def test_cut_off_target_is_a_typed_error() -> None:
    pl = planner(1, 3)
    pl.set_dead_tiles([(0, 1)])
    with pytest.raises(NoPathError) as info:
        pl.plan(T(0, 0), T(0, 2))
    assert not info.value.target_blocked
    assert info.value.start == T(0, 0)
    with pytest.raises(NoPathError):
        pl.plan_uncached(T(0, 0), T(0, 2))
    with pytest.raises(NoPathError):
        pl.next_region(T(0, 0), T(0, 2))


def test_cache_is_one_dijkstra_per_target_and_invalidated_on_change(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = []
    real = nx.dijkstra_predecessor_and_distance

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(nx, "dijkstra_predecessor_and_distance", counting)
    pl = planner(4, 4)
    target = T(3, 3)
    for start in pl.partition:
        pl.plan(start, target)
        pl.next_region(start, target)
    assert calls == [target]
    first = pl.plan(T(0, 0), target)
    v0 = pl.version
    # make the first plan's second region dear: a stale cache would keep it
    avoid = first.path[2]
    pl.set_weights(PlanningWeights(region={str(avoid): 10.0}))
    assert pl.version == v0 + 1
    second = pl.plan(T(0, 0), target)
    assert avoid not in second.path
    assert calls == [target, target]
    pl.set_blocked([second.path[2]])
    third = pl.plan(T(0, 0), target)
    assert second.path[2] not in third.path
    assert len(calls) == 3


def test_route_follows_and_replans() -> None:
    pl = planner(3, 3)
    route = Route(pl, T(0, 0), T(2, 2))
    assert route.current == T(0, 0)
    planned_next = route.next
    assert planned_next is not None
    same = route.enter(T(0, 0))
    assert not same.replanned
    assert same.reason == "same region"
    ok = route.enter(planned_next)
    assert not ok.replanned
    assert ok.reason == "as planned"
    assert route.current == planned_next
    # the object slips somewhere unplanned
    surprise = C(1, 1)
    assert surprise != route.next
    upd = route.enter(surprise)
    assert upd.replanned
    assert upd.reason == "unexpected region"
    assert upd.plan.current == surprise
    assert upd.plan.target == T(2, 2)
    assert route.replans == 1
    # weights change under the route
    pl.set_blocked([route.next] if route.next is not None else [])
    refreshed = route.refresh()
    assert refreshed.replanned
    assert refreshed.reason == "weights changed"
    assert_valid_path(pl, refreshed.plan.path)
    while not route.arrived:
        assert route.next is not None
        route.enter(route.next)
    assert route.current == T(2, 2)


def test_weights_config_file(tmp_path: Path) -> None:
    f = tmp_path / "weights.toml"
    f.write_text(
        'blocked = ["TILE(1,1)"]\n'
        "[transition]\ncentre_to_inter_tile = 2.0\n"
        '[region]\n"INTER_TILE((0,0),(0,1))" = 3.0\n'
    )
    w = load_planning_weights(f)
    assert w.transition.centre_to_inter_tile == 2.0
    assert w.transition.tile_to_inter_tile == 1.0
    assert w.region_multipliers() == {S((0, 0), (0, 1)): 3.0}
    assert w.blocked_regions() == {T(1, 1)}
    pl = planner(weights=w)
    assert T(1, 1) in pl.blocked


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("[transition]\ncentre_to_inter_tile = -1.0\n", "transition.centre_to_inter_tile"),
        ("[transition]\ncentre_to_tile = 2.0\n", "transition.centre_to_tile"),
        ('[region]\n"TILE(0,0)" = 0.0\n', "region"),
        ('[region]\n"CORNER(0,0)" = 2.0\n', "region"),
        ('blocked = ["TILE(x,0)"]\n', "blocked"),
        ("[transition\n", "not valid TOML"),
    ],
)
def test_bad_weights_config_names_the_field(tmp_path: Path, text: str, where: str) -> None:
    f = tmp_path / "w.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_planning_weights(f)
    assert info.value.source == str(f)
    assert where in str(info.value)


def test_missing_weights_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_planning_weights(tmp_path / "nope.toml")


def test_weights_naming_regions_off_this_array_are_refused() -> None:
    with pytest.raises(UnknownRegionError):
        planner(weights=PlanningWeights(region={"TILE(5,5)": 2.0}))
    pl = planner()
    with pytest.raises(UnknownRegionError):
        pl.plan(T(0, 0), T(3, 3))
    with pytest.raises(UnknownRegionError):
        pl.set_blocked([C(4, 4)])
