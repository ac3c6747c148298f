"""The per-object controller interface: the registry (built in, entry points,
module:attribute), the paper's machine as one implementation, and the hooks
several objects need (the gate, an imposed route, the served tiles, dwell)."""

from __future__ import annotations

import importlib
import sys
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from tilenet.control import (
    DEFAULT_CONTROLLER,
    TRANSITIONS,
    CommandKind,
    Controller,
    ControllerConfig,
    ControllerContext,
    ControllerLoadError,
    Event,
    ObjectController,
    Phase,
    StepResult,
    UnknownControllerError,
    available_controllers,
    controller_factory,
    controller_name_for,
    make_controller,
    paper_controller,
)
from tilenet.control.interface import final_reason
from tilenet.geometry import ArrayGeometry
from tilenet.planning import ImposedPathError
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import TrackingState, TrackSample

DT = 0.02
GEOM = ArrayGeometry(rows=2, cols=2)
TILE00 = (-130.5, 130.5)
STRIP_N = (0.0, 130.5)  # INTER_TILE((0,0),(0,1))
TILE01 = (130.5, 130.5)
TILE11 = (130.5, -130.5)
T00, T01, T11 = RegionId.tile(0, 0), RegionId.tile(0, 1), RegionId.tile(1, 1)
N_STRIP = RegionId.inter_tile((0, 0), (0, 1))
E_STRIP = RegionId.inter_tile((0, 1), (1, 1))


def context(target: tuple[float, float] = TILE01, **kw: object) -> ControllerContext:
    return ControllerContext.build(GEOM, "cube", target, **kw)  # type: ignore[arg-type]


def steps(
    ctl: ObjectController, xy: tuple[float, float], start: float, end: float
) -> Iterator[tuple[float, StepResult]]:
    for k in range(round((end - start) / DT)):
        t = start + k * DT
        yield t, ctl.step(t, TrackSample(t, xy[0], xy[1], 25.0), TrackingState.OK)


def last(ctl: ObjectController, xy: tuple[float, float], start: float, end: float) -> StepResult:
    out = None
    for _, res in steps(ctl, xy, start, end):
        out = res
    assert out is not None
    return out


# ---------------------------------------------------------------------- registry


def test_the_paper_controller_is_built_in_and_declared_as_an_entry_point() -> None:
    names = available_controllers()
    assert names[DEFAULT_CONTROLLER] == "tilenet.control.registry:paper_controller"
    assert controller_factory("paper") is paper_controller
    built = make_controller(context())
    assert isinstance(built, Controller)
    assert isinstance(built, ObjectController)


def test_the_registry_controller_behaves_exactly_as_one_built_directly() -> None:
    direct = Controller(RegionPartition(GEOM), TILE01, ControllerConfig())
    chosen = make_controller(context())
    track = [(TILE00, 0.0, 3.0), (STRIP_N, 3.0, 5.0), (TILE01, 5.0, 9.0)]
    for xy, a, b in track:
        for (_, r1), (_, r2) in zip(steps(direct, xy, a, b), steps(chosen, xy, a, b), strict=True):
            assert r1.state == r2.state
            np.testing.assert_array_equal(r1.commands.poses, r2.commands.poses)
            np.testing.assert_array_equal(r1.commands.kinds, r2.commands.kinds)
            assert r1.changes == r2.changes
    assert direct.phase is Phase.REACHED


def test_selection_per_kind_falls_back_in_order() -> None:
    table = {"sphere": "rolling", "default": "mine"}
    assert controller_name_for("sphere", None, table) == "rolling"
    assert controller_name_for("cube", None, table) == "mine"
    assert controller_name_for("cube", "explicit", table) == "explicit"
    assert controller_name_for("cube") == DEFAULT_CONTROLLER


def test_an_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(UnknownControllerError, match=r"unknown controller 'nope'.*paper"):
        controller_factory("nope")


PLUGIN = '''
from tilenet.control import Controller

class SlowDwell(Controller):
    """The paper's machine with a 1.5 s dwell on strips."""

    def dwell_s(self, region):
        return 1.5 if region.kind.value == "INTER_TILE" else self.config.dwell_s

def make(context):
    return SlowDwell(context.partition, context.target, context.config)

def not_a_controller(context):
    return 42

NOT_CALLABLE = 7
'''


@pytest.fixture
def plugin(tmp_path: Path) -> Iterator[str]:
    """A package on sys.path with a dist-info declaring two ``tilenet.controllers``."""
    name = "tilenet_test_plugin_ctl"
    (tmp_path / f"{name}.py").write_text(PLUGIN)
    info = tmp_path / f"{name}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        textwrap.dedent(f"""\
        [tilenet.controllers]
        slow-dwell = {name}:make
        broken = {name}:not_a_controller
        missing = {name}_absent:make
        """)
    )
    sys.path.insert(0, str(tmp_path))
    importlib.invalidate_caches()
    try:
        yield name
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop(name, None)
        importlib.invalidate_caches()


def test_a_third_party_controller_loads_by_entry_point_and_its_dwell_hook_counts(
    plugin: str,
) -> None:
    assert available_controllers()["slow-dwell"] == f"{plugin}:make"
    ctl = make_controller(context(), "slow-dwell")
    assert type(ctl).__name__ == "SlowDwell"
    assert ctl.dwell_s(N_STRIP) == 1.5
    last(ctl, TILE00, 0.0, 3.0)  # confirmed TILE(0,0) (0.5 s dwell), centred
    # 1.0 s on the strip is past the paper's dwell but not this controller's.
    res = last(ctl, STRIP_N, 3.0, 4.0)
    assert res.state.region == T00
    res = last(ctl, STRIP_N, 4.0, 4.6)
    assert res.state.region == N_STRIP
    # The same track under the paper's machine confirms the strip within 0.5 s.
    paper = make_controller(context())
    last(paper, TILE00, 0.0, 3.0)
    assert last(paper, STRIP_N, 3.0, 3.6).state.region == N_STRIP


def test_a_module_attribute_name_is_imported_directly(plugin: str) -> None:
    ctl = make_controller(context(), f"{plugin}:make")
    assert type(ctl).__name__ == "SlowDwell"


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("broken", r"returned a int, expected an ObjectController"),
        ("missing", r"cannot be imported"),
        ("{plugin}:NOT_CALLABLE", r"expected a callable factory, got int"),
        ("{plugin}:absent_attr", r"cannot be imported"),
    ],
)
def test_a_declared_controller_that_cannot_be_used_says_why(
    plugin: str, name: str, match: str
) -> None:
    with pytest.raises(ControllerLoadError, match=match):
        make_controller(context(), name.format(plugin=plugin))


# ---------------------------------------------------------------------- the gate


class Gate:
    """A scripted gate: grants when ``open``; records every question."""

    def __init__(self) -> None:
        self.open = False
        self.asked: list[tuple[RegionId, RegionId]] = []

    def __call__(self, current: RegionId, nxt: RegionId) -> bool:
        self.asked.append((current, nxt))
        return self.open


def test_without_a_grant_the_machine_waits_with_its_own_tiles_neutral() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE01)
    gate = Gate()
    ctl.gate = gate
    last(ctl, TILE00, 0.0, 1.0)  # confirmed TILE(0,0), centring (no grant needed)
    assert ctl.phase is Phase.CENTRING
    assert gate.asked == []
    res = last(ctl, TILE00, 1.0, 3.0)  # centred → wants TILE(0,0) → strip: not granted
    assert res.state.phase is Phase.WAITING
    assert res.served == frozenset({(0, 0)})
    assert np.all(res.commands.kinds == CommandKind.MOVE)
    np.testing.assert_allclose(res.commands.poses[..., 1], 0.0)  # every tile flat
    assert gate.asked[-1] == (T00, N_STRIP)
    # Waiting is not being stuck: no vibration however long it lasts.
    res = last(ctl, TILE00, 3.0, 12.0)
    assert res.state.phase is Phase.WAITING
    gate.open = True
    granted = last(ctl, TILE00, 12.0, 12.02)
    assert granted.state.phase is Phase.MOVING
    assert [c.event for c in granted.changes] == [Event.GRANTED]
    assert granted.served == frozenset({(0, 0), (0, 1)})
    assert granted.commands.label.startswith("TILE(0,0)→INTER_TILE")
    # The stuck clock starts at the grant: 4.9 s later still moving, not vibrating.
    assert last(ctl, TILE00, 12.02, 16.9).state.phase is Phase.MOVING
    assert last(ctl, TILE00, 16.9, 17.2).state.phase is Phase.VIBRATING


def test_waiting_is_in_the_transition_table_only_where_a_move_is_asked_for() -> None:
    has_blocked = {p for p, row in TRANSITIONS.items() if Event.BLOCKED in row}
    assert has_blocked == {Phase.MOVING, Phase.VIBRATING}
    assert TRANSITIONS[Phase.WAITING][Event.GRANTED] is Phase.MOVING
    assert TRANSITIONS[Phase.WAITING][Event.LOST] is Phase.TRACKING_LOST


def test_served_tiles_follow_the_phase() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE11)
    first = ctl.step(0.0, TrackSample(0.0, *STRIP_N, 25.0), TrackingState.OK)
    assert first.state.phase is Phase.STARTING
    assert first.served == frozenset()
    res = last(ctl, STRIP_N, 0.02, 0.6)  # confirmed the strip → moving on toward the target
    assert res.state.phase is Phase.MOVING
    nxt = res.state.next_region
    assert nxt is not None
    assert res.served == frozenset(N_STRIP.tiles) | frozenset(nxt.tiles)
    lost = ctl.step(0.7, TrackSample.lost(0.7), TrackingState.LOST)
    assert lost.state.phase is Phase.TRACKING_LOST
    assert lost.served == frozenset(N_STRIP.tiles)


# ---------------------------------------------------------------------- imposed routes


def walk(ctl: Controller, path: Sequence[tuple[float, float]], t: float, each: float) -> float:
    for xy in path:
        last(ctl, xy, t, t + each)
        t += each
    return t


def test_an_imposed_route_replaces_the_shortest_path_until_the_object_strays() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE11)
    # Shortest from TILE(0,0) to TILE(1,1) goes through CENTRE(0,0) or a strip;
    # impose the long way round, over TILE(0,1), before the first confirmation.
    path = (T00, N_STRIP, T01, E_STRIP, T11)
    ctl.follow(path, 0.0)
    last(ctl, TILE00, 0.0, 0.6)
    assert ctl.route is not None
    assert ctl.route.imposed
    assert ctl.route.plan.path == path
    assert ctl.route.next == N_STRIP
    t = walk(ctl, [STRIP_N, TILE01], 0.6, 0.8)
    assert ctl.route.plan.path == path[2:]
    # Sliding into CENTRE(0,0) instead of the east strip: back to the shortest path.
    res = last(ctl, (0.0, 0.0), t, t + 0.6)
    entry = res.entries[-1] if res.entries else None
    assert ctl.confirmed == RegionId.centre(0, 0)
    assert not ctl.route.imposed
    assert ctl.route.replans == 1
    assert entry is None or entry.replanned


def test_a_route_that_leaves_the_target_restarts_a_machine_that_had_reached_it() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE01)
    t = walk(ctl, [TILE00, STRIP_N], 0.0, 2.0)
    res = last(ctl, TILE01, t, t + 3.0)
    assert res.state.phase is Phase.REACHED
    t += 3.0
    # Make way: out to the east strip and back.
    ctl.follow((T01, E_STRIP, T01), t)
    assert ctl.phase in (Phase.CENTRING, Phase.MOVING)
    res = last(ctl, TILE01, t, t + 2.5)  # centred, then moving out: not reached
    assert res.state.phase is Phase.MOVING
    assert res.state.next_region == E_STRIP
    t = walk(ctl, [(130.5, 0.0)], t + 2.5, 1.0)
    assert ctl.confirmed == E_STRIP
    res = last(ctl, TILE01, t, t + 3.0)
    assert res.state.phase is Phase.REACHED


def test_an_imposed_route_must_fit_the_array_and_the_object() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE01)
    with pytest.raises(ImposedPathError, match="ending at the target region"):
        ctl.follow((T00, N_STRIP), 0.0)
    last(ctl, TILE00, 0.0, 0.6)
    with pytest.raises(ImposedPathError, match="from the confirmed region TILE"):
        ctl.follow((N_STRIP, T01), 0.6)
    with pytest.raises(ImposedPathError, match="edge neighbours"):
        ctl.follow((T00, T01), 0.6)  # tiles are not adjacent regions
    ctl.planner.set_blocked({N_STRIP})
    with pytest.raises(ImposedPathError, match=r"not TILE\(0,0\) → INTER_TILE"):
        ctl.follow((T00, N_STRIP, T01), 0.6)


def test_final_reason_names_only_the_final_phases() -> None:
    ctl = Controller(RegionPartition(GEOM), TILE11)
    assert final_reason(ctl, Phase.REACHED) == f"reached target {ctl.target} mm"
    assert final_reason(ctl, Phase.OFF_ARRAY) == "the object left the array"
    assert final_reason(ctl, Phase.NO_PATH) == str(ctl.no_path)
    for phase in set(Phase) - {Phase.REACHED, Phase.OFF_ARRAY, Phase.NO_PATH}:
        assert final_reason(ctl, phase) is None, phase
