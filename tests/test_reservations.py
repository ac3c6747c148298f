"""Run-time reservations: no tile held by two objects, the plan's order of uses
enforced, wait cycles found, progress along a plan, conflicts recorded."""

from __future__ import annotations

import itertools

from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.cooperative import Agent, plan_cooperative
from tilenet.coordinator.reservations import Reservations
from tilenet.geometry import ArrayGeometry
from tilenet.planning import RegionPlanner
from tilenet.regions import RegionId, RegionPartition

T = RegionId.tile
S = RegionId.inter_tile
PART = RegionPartition(ArrayGeometry(rows=2, cols=4))
PLANNER = RegionPlanner(PART)


def test_a_tile_is_never_granted_to_two_objects() -> None:
    res = Reservations()
    res.add(1, T(0, 0))
    res.add(2, T(0, 2))
    res.set_plan(plan_cooperative([Agent(1, T(0, 0), T(0, 0), PLANNER)]))
    # Object 2 is unplanned here: it waits for a plan.
    d2 = res.request(2, T(0, 2), S((0, 1), (0, 2)), 0.0)
    assert not d2.granted
    assert d2.reason == "planning"
    assert res.holds(2) == {(0, 2)}


def test_a_held_tile_refuses_the_other_object_until_released() -> None:
    res = Reservations()
    plan = plan_cooperative(
        [Agent(1, T(0, 0), T(0, 1), PLANNER), Agent(2, T(0, 3), T(0, 2), PLANNER)]
    )
    res.add(1, T(0, 0))
    res.add(2, T(0, 3))
    res.set_plan(plan)
    assert res.request(1, T(0, 0), S((0, 0), (0, 1)), 0.0).granted
    assert res.holds(1) == {(0, 0), (0, 1)}
    assert res.request(2, T(0, 3), S((0, 2), (0, 3)), 0.1).granted  # (0,2),(0,3): free
    assert res.owner((0, 1)) == 1
    assert not set(res.holds(1)) & set(res.holds(2))
    # A tile another holds is refused as held, naming the holder.
    res._tracks[2].path = None
    res._planned = True
    d = res._decide(2, T(0, 2), S((0, 1), (0, 2)), frozenset({(0, 1), (0, 2)}))
    assert not d.granted
    assert d.reason == "held"
    assert d.blockers == (1,)


def test_the_plan_order_holds_back_a_later_user_of_a_tile() -> None:
    # Head-on on row 0 of a 2×4: one of them goes round; whoever uses a shared
    # tile later in the plan must wait until the earlier user is past it.
    plan = plan_cooperative(
        [Agent(1, T(0, 0), T(0, 3), PLANNER), Agent(2, T(0, 3), T(0, 0), PLANNER)]
    )
    res = Reservations()
    res.add(1, T(0, 0))
    res.add(2, T(0, 3))
    res.set_plan(plan)
    uses = plan.tile_uses()
    shared = [
        (tile, u)
        for tile, u in uses.items()
        if len({x.object_id for x in u}) > 1 and tile not in ((0, 0), (0, 3))
    ]
    assert shared, "the two routes share a tile"
    tile, order = shared[0]
    first, later = order[0].object_id, next(u for u in order if u.object_id != order[0].object_id)
    path = plan.paths[later.object_id]
    # Walk the later object up to its move that needs the shared tile.
    t = 0
    while tile not in path.footprint_at(t):
        if path.steps[t + 1] != path.steps[t]:
            assert res.request(later.object_id, path.steps[t], path.steps[t + 1], t).granted
            assert res.entered(later.object_id, path.steps[t + 1])
        t += 1
    d = res.request(later.object_id, path.steps[t], path.steps[t + 1], t)
    assert not d.granted
    assert d.reason in ("order", "held")
    assert first in d.blockers
    # The earlier object goes all the way: then the later one may go.
    fp = plan.paths[first]
    for u, v in itertools.pairwise(fp.regions):
        assert res.request(first, u, v, 10.0).granted
        assert res.entered(first, v)
        res.settle(first, frozenset(v.tiles))
    assert res.request(later.object_id, path.steps[t], path.steps[t + 1], 20.0).granted
    assert res.waits_resolved == 1


def test_entering_an_unplanned_region_asks_for_a_new_plan() -> None:
    plan = plan_cooperative([Agent(1, T(0, 0), T(0, 2), PLANNER)])
    res = Reservations()
    res.add(1, T(0, 0))
    res.set_plan(plan)
    assert not res.replan_wanted
    assert res.entered(1, T(0, 0))
    assert not res.entered(1, S((0, 0), (1, 0)))
    assert res.replan_wanted
    # Off its plan, a move waits for the next plan.
    d = res.request(1, S((0, 0), (1, 0)), T(1, 0), 1.0)
    assert not d.granted
    assert d.reason == "planning"
    assert d.on_plan is False


def test_a_wait_cycle_is_found() -> None:
    res = Reservations()
    res.add(1, T(0, 0))
    res.add(2, T(0, 1))
    res.add(3, T(1, 3))
    res.set_plan(plan_cooperative([]))
    # Two objects that each hold a tile the other asks for.
    d1 = res.request(1, T(0, 0), S((0, 0), (0, 1)), 0.0)
    d2 = res.request(2, T(0, 1), S((0, 0), (0, 1)), 0.0)
    assert not d1.granted
    assert d1.blockers == (2,)
    assert not d2.granted
    assert d2.blockers == (1,)
    assert res.deadlock() == (1, 2)
    res.stop_waiting(2)
    assert res.deadlock() is None


def test_a_region_held_by_another_is_recorded_once_as_a_conflict() -> None:
    res = Reservations()
    res.add(1, T(0, 0))
    res.add(2, T(0, 1))
    # Object 1 slides into the strip whose tile (0, 1) object 2 holds.
    taken = res.settle(1, frozenset(S((0, 0), (0, 1)).tiles))
    assert taken == {(0, 1)}
    res.settle(1, frozenset(S((0, 0), (0, 1)).tiles))
    assert res.conflicts == [(1, ((0, 1),), (2,))]
    assert res.holds(1) == {(0, 0)}


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(1, 4),
            st.sampled_from(list(PART)),
            st.sampled_from(list(PART)),
        ),
        max_size=40,
    )
)
def test_any_sequence_of_requests_keeps_the_tiles_exclusive(
    ops: list[tuple[int, RegionId, RegionId]],
) -> None:
    res = Reservations()
    agents = [Agent(o, T(o % 2, o % 4), T((o + 1) % 2, (o + 2) % 4), PLANNER) for o in range(1, 5)]
    for a in agents:
        res.add(a.object_id, a.start)
    res.set_plan(plan_cooperative(agents))
    for obj, a, b in ops:
        if a.is_adjacent(b):
            res.request(obj, a, b, 0.0)
        else:
            res.settle(obj, frozenset(a.tiles))
        held = [res.holds(o) for o in range(1, 5)]
        for x, y in itertools.combinations(held, 2):
            assert not x & y
