"""Cooperative route planning: plans never need one tile for two objects at one step,
head-on meetings are resolved, parked objects make way, sequential plans take turns."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tilenet.cooperative import Agent, CooperativePlan, TimedPath, footprint, plan_cooperative
from tilenet.geometry import ArrayGeometry
from tilenet.planning import PlanningWeights, RegionPlanner
from tilenet.regions import RegionId, RegionPartition

T = RegionId.tile


def planner(rows: int, cols: int, blocked: tuple[str, ...] = ()) -> RegionPlanner:
    part = RegionPartition(ArrayGeometry(rows=rows, cols=cols))
    return RegionPlanner(part, PlanningWeights(blocked=blocked))


def assert_conflict_free(plan: CooperativePlan) -> None:
    """No two paths share a tile at any step, parking included."""
    paths = list(plan.paths.values())
    end = max((p.arrival for p in paths), default=0) + 2
    for t in range(end):
        for a, b in itertools.combinations(paths, 2):
            shared = a.footprint_at(t) & b.footprint_at(t)
            assert not shared, f"objects {a.object_id}, {b.object_id} share {shared} at step {t}"


def assert_walkable(path: TimedPath, pl: RegionPlanner) -> None:
    for u, v in itertools.pairwise(path.steps):
        assert u == v or pl.edge_weight(u, v) < float("inf"), f"{u} → {v}"


def test_footprint_is_both_regions_tiles() -> None:
    strip = RegionId.inter_tile((0, 0), (0, 1))
    assert footprint(T(0, 0)) == {(0, 0)}
    assert footprint(T(0, 0), strip) == {(0, 0), (0, 1)}
    assert footprint(strip, RegionId.centre(0, 0)) == {(0, 0), (0, 1), (1, 0), (1, 1)}


def test_objects_on_separate_routes_go_at_once() -> None:
    pl = planner(3, 3)
    plan = plan_cooperative([Agent(1, T(0, 0), T(0, 2), pl), Agent(2, T(2, 2), T(2, 0), pl)])
    assert not plan.unplanned
    assert_conflict_free(plan)
    assert {p.resolution for p in plan.paths.values()} == {"none"}
    assert all(p.waits == 0 for p in plan.paths.values())


def test_a_route_through_anothers_start_waits_for_it_to_get_out() -> None:
    pl = planner(2, 2)
    plan = plan_cooperative([Agent(1, T(0, 0), T(1, 1), pl), Agent(2, T(1, 1), T(0, 0), pl)])
    assert not plan.unplanned
    assert_conflict_free(plan)
    first = plan.paths[1]
    # Object 2 holds TILE(1,1) for the first steps; object 1 may not touch it before.
    assert all((1, 1) not in first.footprint_at(t) for t in range(4))


def test_a_head_on_meeting_in_a_two_row_corridor_is_rerouted() -> None:
    pl = planner(2, 4)
    plan = plan_cooperative([Agent(1, T(0, 0), T(0, 3), pl), Agent(2, T(0, 3), T(0, 0), pl)])
    assert not plan.unplanned
    assert_conflict_free(plan)
    assert plan.paths[1].resolution == "none"
    assert plan.paths[2].resolution in ("reroute", "wait", "yield")
    assert any(r.i == 2 for r in plan.paths[2].regions)  # it uses row 1


def test_a_swap_in_a_one_row_corridor_has_no_plan_and_says_why() -> None:
    pl = planner(1, 4)
    plan = plan_cooperative([Agent(1, T(0, 0), T(0, 3), pl), Agent(2, T(0, 3), T(0, 0), pl)])
    assert len(plan.paths) == 1
    ((_failed, why),) = plan.unplanned.items()
    assert "no conflict-free path" in why or "taken for ever" in why
    assert plan.attempts >= 1


def test_a_parked_object_on_the_only_route_yields_and_comes_back() -> None:
    # 2×3 with row 1 closed except TILE(1,1) below TILE(0,1): an alcove.
    blocked = (
        "TILE(1,0)",
        "TILE(1,2)",
        "INTER_TILE((1,0),(1,1))",
        "INTER_TILE((1,1),(1,2))",
        "INTER_TILE((0,0),(1,0))",
        "INTER_TILE((0,2),(1,2))",
        "CENTRE(0,0)",
        "CENTRE(0,1)",
    )
    pl = planner(2, 3, blocked)
    parked = Agent(7, T(0, 1), T(0, 1), pl)
    mover = Agent(3, T(0, 0), T(0, 2), pl)
    plan = plan_cooperative([parked, mover])  # the parked one is planned last anyway
    assert not plan.unplanned
    assert plan.order == (3, 7)
    assert_conflict_free(plan)
    way = plan.paths[7]
    assert way.resolution == "yield"
    assert way.regions[0] == way.regions[-1] == T(0, 1)
    assert T(1, 1) in way.regions
    assert plan.paths[3].regions[-1] == T(0, 2)
    for p in plan.paths.values():
        assert_walkable(p, pl)


def test_an_unmovable_object_is_an_obstacle_for_ever() -> None:
    pl = planner(2, 3)
    stuck = Agent(1, T(0, 1), T(1, 2), pl, movable=False)
    mover = Agent(2, T(0, 0), T(0, 2), pl)
    plan = plan_cooperative([mover, stuck])
    assert plan.order[0] == 1
    assert plan.paths[1].regions == (T(0, 1),)
    assert all((0, 1) not in plan.paths[2].footprint_at(t) for t in range(30))
    assert_conflict_free(plan)


def test_sequential_plans_start_each_object_after_the_previous_arrived() -> None:
    pl = planner(3, 3)
    agents = [Agent(1, T(0, 0), T(0, 2), pl), Agent(2, T(2, 0), T(2, 2), pl)]
    par = plan_cooperative(agents)
    seq = plan_cooperative(agents, sequential=True)
    assert par.paths[2].steps[1] != T(2, 0)  # in parallel it leaves at once
    first = seq.paths[seq.order[0]]
    second = seq.paths[seq.order[1]]
    assert set(second.steps[: first.arrival + 1]) == {second.steps[0]}
    assert_conflict_free(seq)


def test_tile_uses_are_ordered_and_disjoint() -> None:
    pl = planner(2, 4)
    plan = plan_cooperative([Agent(1, T(0, 0), T(0, 3), pl), Agent(2, T(0, 3), T(0, 0), pl)])
    for tile, uses in plan.tile_uses().items():
        firsts = [u.first for u in uses]
        assert firsts == sorted(firsts)
        for a, b in itertools.pairwise(uses):
            if a.object_id != b.object_id:
                assert a.last < b.first, (tile, a, b)
    # The parked goals stay in use for ever.
    assert any(u.last == float("inf") for u in plan.tile_uses()[(0, 3)])


def test_planning_is_deterministic() -> None:
    pl = planner(4, 4)
    agents = [
        Agent(1, T(0, 0), T(3, 3), pl),
        Agent(2, T(3, 3), T(0, 0), pl),
        Agent(3, T(0, 3), T(3, 0), pl),
        Agent(4, T(3, 0), T(0, 3), pl),
    ]
    a, b = plan_cooperative(agents), plan_cooperative(agents)
    assert a.order == b.order
    assert {k: p.steps for k, p in a.paths.items()} == {k: p.steps for k, p in b.paths.items()}


def test_duplicate_ids_are_refused() -> None:
    pl = planner(2, 2)
    with pytest.raises(ValueError, match="unique"):
        plan_cooperative([Agent(1, T(0, 0), T(1, 1), pl), Agent(1, T(1, 1), T(0, 0), pl)])


TILES_4X4 = [(r, c) for r in range(4) for c in range(4)]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(min_value=2, max_value=5).flatmap(
        lambda k: st.tuples(
            st.permutations(TILES_4X4).map(lambda p: p[:k]),
            st.permutations(TILES_4X4).map(lambda p: p[:k]),
        )
    )
)
def test_any_plan_on_4x4_is_conflict_free_and_walkable(
    case: tuple[list[tuple[int, int]], list[tuple[int, int]]],
) -> None:
    starts, goals = case
    pl = planner(4, 4)
    agents = [
        Agent(i + 1, T(*s), T(*g), pl) for i, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]
    plan = plan_cooperative(agents)
    assert_conflict_free(plan)
    for p in plan.paths.values():
        assert p.steps[0] == next(a.start for a in agents if a.object_id == p.object_id)
        assert p.steps[-1] == next(a.goal for a in agents if a.object_id == p.object_id)
        assert_walkable(p, pl)
    assert set(plan.paths) | set(plan.unplanned) == {a.object_id for a in agents}
