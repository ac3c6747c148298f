"""The several-object coordinator's tick, on scripted object tracks (no array: the
tick does no I/O): plans, gates, served tiles, waiting, yielding, deadlocks,
retirement, and every object's events tagged with its id."""

from __future__ import annotations

from collections.abc import Mapping
from typing import cast

import numpy as np
import pytest

from tilenet.aliases import NEUTRAL_POSE
from tilenet.control import CommandKind, Controller, ControllerConfig, Phase
from tilenet.coordinator import Event, EventKind, EventSink
from tilenet.coordinator.fleet import FleetCoordinator, FleetStep
from tilenet.coordinator.reservations import Decision, _Waiting
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient
from tilenet.planning import PlanningWeights
from tilenet.regions import RegionId, RegionPartition
from tilenet.tasks import ObjectTask
from tilenet.tracking import ObjectTracker, TrackSample

DT = 0.02
T = RegionId.tile


class Scripted(ObjectTracker):
    """A tracker whose object is wherever the test says."""

    def __init__(self, oid: int) -> None:
        super().__init__(name=f"scripted {oid}")
        self.oid = oid

    def at(self, now: float, xy: tuple[float, float]) -> None:
        self._publish(TrackSample(now, xy[0], xy[1], 25.0, object_id=self.oid))


class Rig:
    """A fleet on a ``rows`` × ``cols`` array with scripted objects."""

    def __init__(self, rows: int, cols: int, config: ControllerConfig | None = None, **kw: object):
        self.geom = ArrayGeometry(rows=rows, cols=cols)
        self.part = RegionPartition(self.geom)
        self.config = config or ControllerConfig()
        self.events: list[Event] = []
        sink = EventSink(log=False)
        sink.subscribe(self.events.append)
        self.fleet = FleetCoordinator(
            cast(ArrayClient, object()),
            self.geom,
            self.config,
            events=sink,
            **kw,  # type: ignore[arg-type]
        )
        self.trackers: dict[int, Scripted] = {}
        self.where: dict[int, tuple[float, float]] = {}
        self.t = 0.0

    def centre(self, rid: RegionId) -> tuple[float, float]:
        return self.part.region(rid).centre

    def add(self, oid: int, start: RegionId, target: RegionId) -> Controller:
        task = ObjectTask(id=oid, kind="cube", start=self.centre(start), target=self.centre(target))
        ctl = Controller(self.part, task.target, self.config)
        self.trackers[oid] = Scripted(oid)
        self.where[oid] = self.centre(start)
        self.fleet.add_object(task, ctl, self.trackers[oid], self.t)
        return ctl

    def run(self, seconds: float) -> FleetStep:
        step = None
        for _ in range(round(seconds / DT)):
            for oid, xy in self.where.items():
                self.trackers[oid].at(self.t, xy)
            step = self.fleet.tick(self.t)
            self.t += DT
        assert step is not None
        return step

    def of(self, kind: EventKind, oid: int | None = None) -> list[Event]:
        return [
            e
            for e in self.events
            if e.kind is kind and (oid is None or e.context.get("object") == oid)
        ]


def served_disjoint(step: FleetStep, rig: Rig) -> None:
    sets = [res.served & rig.fleet.reservations.holds(oid) for oid, res in step.results.items()]
    for i, a in enumerate(sets):
        for b in sets[i + 1 :]:
            assert not a & b


def test_two_objects_are_planned_together_and_move_at_once_on_their_own_tiles() -> None:
    rig = Rig(2, 2)
    rig.add(1, T(0, 0), T(1, 1))
    rig.add(2, T(1, 1), T(0, 0))
    step = rig.run(0.4)  # dwell not over: nobody located, nothing planned
    assert not rig.of(EventKind.COOPERATIVE_PLAN)
    step = rig.run(2.0)  # confirmed, centred on their tiles, then granted their first moves
    plans = rig.of(EventKind.COOPERATIVE_PLAN)
    assert len(plans) == 1
    assert plans[0].fields["why"] == "arrival"
    assert {e.context["object"] for e in rig.of(EventKind.ROUTE_PLANNED)} == {1, 2}
    phases = {oid: res.state.phase for oid, res in step.results.items()}
    assert phases == {1: Phase.MOVING, 2: Phase.MOVING}
    served_disjoint(step, rig)
    cmds = step.commands
    for _oid, res in step.results.items():
        for tile in res.served:
            assert cmds.kinds[tile] == res.commands.kinds[tile]
            np.testing.assert_array_equal(cmds.poses[tile], res.commands.poses[tile])
    every = {t for res in step.results.values() for t in res.served}
    for tile in {(r, c) for r in range(2) for c in range(2)} - every:
        assert cmds.kinds[tile] == CommandKind.MOVE
        np.testing.assert_array_equal(cmds.poses[tile], NEUTRAL_POSE)
    # Every object's events carry its id; the serving stream is per object.
    for e in rig.of(EventKind.PHASE):
        assert e.context["object"] in (1, 2)
    serving = rig.of(EventKind.SERVING)
    assert {e.context["object"] for e in serving} == {1, 2}


def test_sequential_mode_moves_one_object_at_a_time() -> None:
    rig = Rig(3, 3, mode="sequential")
    rig.add(1, T(0, 0), T(0, 2))
    rig.add(2, T(2, 0), T(2, 2))
    step = rig.run(3.0)
    phases = sorted(res.state.phase.value for res in step.results.values())
    assert phases == ["MOVING", "WAITING"]
    waiting = next(oid for oid, r in step.results.items() if r.state.phase is Phase.WAITING)
    waits = rig.of(EventKind.RESERVATION_WAIT, waiting)
    assert waits[-1].fields["reason"] == "turn"


def test_a_parked_object_on_the_only_route_yields_then_the_other_passes() -> None:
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
    rig = Rig(2, 3, ControllerConfig(planning=PlanningWeights(blocked=blocked)))
    parked = rig.add(7, T(0, 1), T(0, 1))
    rig.add(3, T(0, 0), T(0, 2))
    rig.run(2.0)
    (route,) = rig.of(EventKind.ROUTE_PLANNED, 7)[-1:]
    assert route.fields["resolution"] == "yield"
    assert route.fields["path"][0] == route.fields["path"][-1] == "TILE(0,1)"
    assert "TILE(1,1)" in route.fields["path"]
    assert parked.phase is not Phase.REACHED  # it was started again to make way
    # The mover may not take TILE(0,1)'s tile while the parked object is there.
    rig.run(1.5)
    assert rig.fleet.reservations.owner((0, 1)) == 7
    assert rig.of(EventKind.RESERVATION_WAIT, 3)
    assert {b for e in rig.of(EventKind.RESERVATION_WAIT, 3) for b in e.fields["blockers"]} == {7}
    # Object 7 goes down into the alcove: then object 3 is granted its way.
    rig.where[7] = rig.centre(RegionId.inter_tile((0, 1), (1, 1)))
    rig.run(1.0)
    rig.where[7] = rig.centre(T(1, 1))
    rig.run(3.0)
    assert rig.of(EventKind.RESERVATION_GRANTED, 3)
    assert rig.fleet.reservations.owner((0, 1)) in (None, 3)


def test_an_object_off_its_plan_is_planned_again() -> None:
    rig = Rig(2, 2)
    rig.add(1, T(0, 0), T(1, 1))
    rig.add(2, T(1, 1), T(0, 0))
    rig.run(2.0)
    plans = len(rig.of(EventKind.COOPERATIVE_PLAN))
    # Object 1 slides into the centre instead of following its route.
    rig.where[1] = rig.centre(RegionId.centre(0, 0))
    rig.run(1.0)
    whys = [e.fields["why"] for e in rig.of(EventKind.COOPERATIVE_PLAN)[plans:]]
    assert "deviation" in whys


def test_a_wait_cycle_that_persists_is_broken_by_demoting_its_last_object() -> None:
    rig = Rig(2, 4, deadlock_s=0.5)
    rig.add(1, T(0, 0), T(0, 3))
    rig.add(2, T(0, 3), T(0, 0))
    rig.run(1.0)
    res = rig.fleet.reservations
    waiting = cast(dict[int, _Waiting], res._waiting)
    a, b = T(0, 0), RegionId.inter_tile((0, 0), (0, 1))
    waiting[1] = _Waiting(a, b, rig.t, Decision(False, frozenset(), "held", (2,)))
    waiting[2] = _Waiting(b, a, rig.t, Decision(False, frozenset(), "held", (1,)))
    assert res.deadlock() == (1, 2)
    rig.fleet._coordinate(rig.t)
    assert not rig.of(EventKind.DEADLOCK)  # not yet: it must persist
    rig.fleet._coordinate(rig.t + 0.6)
    (dead,) = rig.of(EventKind.DEADLOCK)
    assert dead.fields["objects"] == [1, 2]
    assert dead.fields["yielder"] == 2
    assert dead.fields["resolution"] in ("none", "wait", "reroute", "yield")
    assert rig.fleet.object_ids == (1, 2)  # 2 was last already
    assert rig.of(EventKind.COOPERATIVE_PLAN)[-1].fields["why"] == "deadlock"
    assert rig.fleet.deadlocks == 1


def test_a_retired_object_frees_its_tiles_and_is_not_stepped() -> None:
    rig = Rig(2, 2)
    rig.add(1, T(0, 0), T(1, 1))
    rig.add(2, T(1, 1), T(0, 0))
    rig.run(1.0)
    assert rig.fleet.reservations.holds(2)
    rig.fleet.retire(2, "fell off", rig.t)
    assert rig.fleet.reservations.holds(2) == frozenset()
    (gone,) = rig.of(EventKind.OBJECT_RETIRED, 2)
    assert gone.fields["reason"] == "fell off"
    assert rig.of(EventKind.SERVING, 2)[-1].fields == {"tiles": [], "held": []}
    del rig.where[2]
    step = rig.run(0.2)
    assert set(step.results) == {1}


def test_objects_are_checked_when_added() -> None:
    rig = Rig(2, 2)
    rig.add(1, T(0, 0), T(1, 1))
    with pytest.raises(ValueError, match="already on the array"):
        rig.add(1, T(1, 1), T(0, 0))
    other = Controller(RegionPartition(ArrayGeometry(rows=3, cols=3)), (0.0, 0.0))
    task = ObjectTask(id=5, kind="cube", start=(0.0, 0.0), target=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"controller is for a \(3, 3\) array"):
        rig.fleet.add_object(task, other, Scripted(5), 0.0)


def _fields(events: list[Event], kind: EventKind) -> list[Mapping[str, object]]:
    return [e.fields for e in events if e.kind is kind]
