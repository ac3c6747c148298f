"""The coordinator against the virtual array (real agents, simulated bus, real protocol
bytes) with a scripted object track, in virtual time (looptime)."""

from __future__ import annotations

import asyncio
import dataclasses
import io
import json
import math
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

import pytest

from firmware_proto.enums import TileMode
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.control import Controller, ControllerConfig, Phase, RuntimeConfig, StepResult
from tilenet.coordinator import Coordinator, RunOutcome, RunRecorder
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import ReplayTracker, TrackSample

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]

T00, STRIP, T01 = (-130.5, 130.5), (0.0, 130.5), (140.0, 130.5)
T10 = (-130.5, -130.5)
ALL = [(0, 0), (0, 1), (1, 0), (1, 1)]
Seg = tuple[float, float, tuple[float, float] | None]


def track(segments: Sequence[Seg], dt: float = 0.01) -> list[TrackSample]:
    """Samples every ``dt`` s; a None position is a frame where the body is not tracked."""
    out: list[TrackSample] = []
    for start, end, xy in segments:
        for k in range(round((end - start) / dt)):
            t = round(start + k * dt, 6)
            out.append(TrackSample.lost(t) if xy is None else TrackSample(t, xy[0], xy[1], 25.0))
    return out


async def run_once(
    segments: Sequence[Seg],
    target: tuple[float, float],
    *,
    config: ControllerConfig | None = None,
    va_config: VirtualArrayConfig | None = None,
    max_time_s: float = 20.0,
    on_tick: Callable[[StepResult, VirtualArray, Coordinator], Awaitable[None]] | None = None,
    after: Callable[[VirtualArray], Awaitable[None]] | None = None,
    strain_margin: float | None = None,
) -> tuple[RunOutcome, list[dict[str, Any]], dict[tuple[int, int], TileMode]]:
    geom = ArrayGeometry(rows=2, cols=2)
    if strain_margin is not None:
        geom = geom.model_copy(update={"strain_margin": strain_margin})
        va_config = dataclasses.replace(va_config or VirtualArrayConfig(), array=geom)
    buf = io.StringIO()
    async with VirtualArray(2, 2, va_config) as va:
        async with HostSession(va.host, retry=DEFAULT_RETRY) as session:
            client = ArrayClient(session, grid=(2, 2))
            async with ReplayTracker(track(segments), speed=1.0) as tracker:
                # The paper's table as written (φ = polar angle; 25° saturates).
                ctl = Controller(
                    RegionPartition(geom), target, config or ControllerConfig(phi_meaning="polar")
                )
                coord: Coordinator | None = None

                async def hook(res: StepResult) -> None:
                    if on_tick is not None:
                        assert coord is not None
                        await on_tick(res, va, coord)

                coord = Coordinator(
                    client, tracker, ctl, geom, recorder=RunRecorder(buf), on_tick=hook
                )
                outcome = await coord.run(max_time_s=max_time_s)
        modes = {rc: va.agent(*rc).mode for rc in va.coords}
        if after is not None:
            await after(va)
    lines = [json.loads(line) for line in buf.getvalue().splitlines()]
    return outcome, lines, modes


TO_T01: list[Seg] = [(0.0, 3.0, T00), (3.0, 4.0, STRIP), (4.0, 12.0, T01)]
#: T00 → T01, then back across the strip to T00.
THERE_AND_BACK: list[Seg] = [
    (0.0, 3.0, T00),
    (3.0, 4.0, STRIP),
    (4.0, 8.0, T01),
    (8.0, 9.0, STRIP),
    (9.0, 15.0, (-135.0, 130.5)),
]


async def test_moves_to_the_target_and_ends_in_safe_hold() -> None:
    outcome, lines, modes = await run_once(TO_T01, T01)
    assert outcome.reached
    assert outcome.phase is Phase.REACHED
    assert outcome.path == (
        RegionId.tile(0, 0),
        RegionId.inter_tile((0, 0), (0, 1)),
        RegionId.tile(0, 1),
    )
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)
    taken = [ln for ln in lines if ln["kind"] == "pose_taken"]
    # TILE → strip: the table's 25° on tile (0,0) is out of reach and the tile saturates it.
    tilt = [
        ln
        for ln in taken
        if ln["tile"] == [0, 0] and ln["requested"][1] == pytest.approx(math.radians(25))
    ]
    assert tilt
    assert tilt[0]["saturated"] is True
    assert tilt[0]["pose"][1] < math.radians(25)
    # Only changes are sent: far fewer poses than ticks × tiles.
    assert len(taken) < outcome.ticks
    assert [ln["new"] for ln in lines if ln.get("event") == "phase"] == [
        "CENTRING",
        "MOVING",  # centred
        "MOVING",  # entered the strip
        "POSITIONING",
        "REACHED",
    ]
    assert lines[-1]["kind"] == "outcome"
    assert lines[-1]["reached"] is True


async def test_heartbeats_keep_tiles_alive_and_stop_at_exit() -> None:
    seen: list[bool] = []

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if res.state.time > 2.0:
            seen.append(
                all(
                    va.agent(*rc).watchdog.armed and not va.agent(*rc).watchdog.latched
                    for rc in ALL
                )
            )

    trips: list[int] = []

    async def after(va: VirtualArray) -> None:
        await asyncio.sleep(1.5)  # past the tiles' 0.5 s heartbeat timeout
        trips.extend(va.agent(*rc).watchdog.trips for rc in ALL)

    # The object never gets anywhere: the run ends on the time limit.
    outcome, _, _ = await run_once([(0.0, 20.0, T00)], T01, max_time_s=4.0, on_tick=on_tick)
    assert not outcome.reached
    assert "time limit" in outcome.reason
    assert seen
    assert all(seen)
    outcome, _, _ = await run_once([(0.0, 20.0, T00)], T01, max_time_s=1.0, after=after)
    assert trips == [1, 1, 1, 1]  # once heartbeats stop, every watchdog trips: they were armed


async def test_tracking_lost_holds_every_tile() -> None:
    held: list[list[TileMode]] = []

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if res.state.phase is Phase.TRACKING_LOST and res.state.time > 3.7:
            held.append([va.agent(*rc).mode for rc in ALL])

    segments: list[Seg] = [(0.0, 3.0, T00), (3.0, 3.6, STRIP), (3.6, 4.6, None), (4.6, 12.0, T01)]
    outcome, lines, _ = await run_once(segments, T01, on_tick=on_tick)
    assert held
    assert all(m == [TileMode.SAFE_HOLD] * 4 for m in held)
    phases = [ln["new"] for ln in lines if ln.get("event") == "phase"]
    assert "TRACKING_LOST" in phases
    assert phases[phases.index("TRACKING_LOST") + 1] == "MOVING"  # resumed
    assert outcome.reached


async def test_off_array_stops_the_run() -> None:
    outcome, _, modes = await run_once([(0.0, 1.0, T00), (1.0, 5.0, (400.0, 0.0))], T01)
    assert outcome.phase is Phase.OFF_ARRAY
    assert not outcome.reached
    assert outcome.reason == "the object left the array"
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)


async def test_missing_tile_is_planned_around() -> None:
    cfg = VirtualArrayConfig(missing=frozenset({(1, 1)}))
    segments: list[Seg] = [(0.0, 2.0, T00), (2.0, 3.0, (-130.5, 0.0)), (3.0, 10.0, T10)]
    outcome, lines, _ = await run_once(segments, T10, va_config=cfg)
    assert outcome.dead_tiles == ((1, 1),)
    assert outcome.reached
    assert all(ln["tile"] != [1, 1] for ln in lines if ln["kind"] == "pose_taken")
    # The record says what was planned around: the dead tile and every region it acts on.
    around = [ln for ln in lines if ln.get("event") == "planning_around"]
    assert around
    assert around[0]["dead"] == [[1, 1]]
    assert str(RegionId.tile(1, 1)) in around[0]["blocked"]


async def test_tile_dying_mid_run_is_detected() -> None:
    config = ControllerConfig(runtime=RuntimeConfig(poll_s=0.2, dead_after=2))

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if 1.5 < res.state.time < 1.52:
            va.kill((0, 1))

    outcome, lines, _ = await run_once([(0.0, 20.0, T00)], T01, config=config, on_tick=on_tick)
    assert (0, 1) in outcome.dead_tiles
    assert outcome.phase is Phase.NO_PATH  # the target sits on the dead tile
    assert "target region is blocked" in outcome.reason
    assert any(ln.get("event") == "tile_dead" and ln["tile"] == [0, 1] for ln in lines)


async def test_tile_behind_a_dead_one_comes_back_when_routing_heals() -> None:
    config = ControllerConfig(runtime=RuntimeConfig(poll_s=0.2, dead_after=2))

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if 1.5 < res.state.time < 1.52:
            va.kill((0, 1))

    # The object stays on TILE(0,0), target TILE(1,0): the run lasts to the time limit.
    outcome, lines, _ = await run_once(
        [(0.0, 20.0, T00)], T10, config=config, on_tick=on_tick, max_time_s=8.0
    )
    assert outcome.dead_tiles == ((0, 1),)
    dead_events = [tuple(ln["tile"]) for ln in lines if ln.get("event") == "tile_dead"]
    alive_events = [tuple(ln["tile"]) for ln in lines if ln.get("event") == "tile_alive"]
    assert (0, 1) not in alive_events
    # Any tile wrongly given up while the array rerouted around (0,1) was revived.
    assert set(dead_events) - {(0, 1)} <= set(alive_events)


async def test_refuse_policy_sends_nothing_that_overstretches() -> None:
    config = ControllerConfig(material_policy="refuse", phi_meaning="polar")
    # A margin tighter than the default 0.45, under which the mirrored strip→tile set
    # (44 % stretch) would pass.
    outcome, lines, _ = await run_once(
        TO_T01, T01, config=config, max_time_s=6.0, strain_margin=0.30
    )
    assert outcome.refusals > 0
    assert outcome.material["refused"] >= 1
    # The paper's strip → tile poses (receiving tile at r = 10) never went out.
    assert not any(
        ln["tile"] == [0, 1] and ln["requested"][2] < 80
        for ln in lines
        if ln["kind"] == "pose_taken"
    )


async def test_saturate_policy_sends_a_blended_set() -> None:
    outcome, lines, _ = await run_once(TO_T01, T01, strain_margin=0.30)
    assert outcome.material["saturated"] >= 1
    drop = [
        ln
        for ln in lines
        if ln["kind"] == "pose_taken" and ln["tile"] == [0, 1] and ln["requested"][2] < 80
    ]
    assert drop
    assert drop[0]["requested"][2] > 10.0  # blended up from the table's r = 10


async def test_error_inside_the_loop_still_leaves_safe_hold() -> None:
    class Boom(Exception):
        pass

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if res.state.phase is Phase.MOVING:
            raise Boom("controller host crashed")

    modes: dict[tuple[int, int], TileMode] = {}

    geom = ArrayGeometry(rows=2, cols=2)
    with pytest.raises(ExceptionGroup) as err:  # noqa: PT012
        async with VirtualArray(2, 2) as va:
            try:
                async with HostSession(va.host, retry=DEFAULT_RETRY) as session:
                    client = ArrayClient(session, grid=(2, 2))
                    async with ReplayTracker(track(TO_T01), speed=1.0) as tracker:
                        ctl = Controller(RegionPartition(geom), T01)
                        coord = Coordinator(
                            client, tracker, ctl, geom, on_tick=lambda r: on_tick(r, va, coord)
                        )
                        await coord.run(max_time_s=20.0)
            finally:
                modes.update({rc: va.agent(*rc).mode for rc in ALL})
    assert err.group_contains(Boom)
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)


async def test_stuck_object_makes_every_tile_vibrate() -> None:
    modes: list[list[TileMode]] = []

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        st = res.state
        if st.phase is Phase.VIBRATING:
            modes.append([va.agent(*rc).mode for rc in ALL])

    # Centred at once, then stuck on TILE(0,0) for good: MOVING for stuck_s, then vibrate.
    config = ControllerConfig(stuck_s=2.0)
    outcome, lines, _ = await run_once(
        [(0.0, 20.0, T00)], T01, config=config, max_time_s=5.0, on_tick=on_tick
    )
    assert not outcome.reached
    phases = [ln["new"] for ln in lines if ln.get("event") == "phase"]
    assert phases == ["CENTRING", "MOVING", "VIBRATING"]
    assert modes
    assert modes[-1] == [TileMode.VIBRATING] * 4


async def test_run_ends_when_the_recording_ends() -> None:
    outcome, lines, modes = await run_once([(0.0, 2.0, T00)], T01, max_time_s=30.0)
    assert outcome.phase is Phase.TRACKING_LOST
    assert "the tracker ended" in outcome.reason
    assert outcome.time_s < 5.0
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)
    track_times = [ln["t"] for ln in lines if ln["kind"] == "track"]
    assert len(track_times) == len(set(track_times))  # each sample recorded once


async def test_cycling_through_targets_from_the_tick_hook() -> None:
    # What `tilenet sim run --cycle` does: keep running, aim at the next target on arrival.
    targets = [T00]
    reached_at: list[float] = []

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if res.state.phase is Phase.REACHED:
            reached_at.append(res.state.time)
            if targets:
                coord.controller.set_target(targets.pop(0), res.state.time)
            else:
                coord.request_stop()

    geom = ArrayGeometry(rows=2, cols=2)
    async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(2, 2))
        async with ReplayTracker(track(THERE_AND_BACK), speed=1.0) as tracker:
            ctl = Controller(RegionPartition(geom), T01)
            coord = Coordinator(client, tracker, ctl, geom, on_tick=lambda r: on_tick(r, va, coord))
            outcome = await coord.run(max_time_s=14.0, stop_when_done=False)
    assert len(reached_at) == 2
    assert outcome.phase is Phase.REACHED
    assert outcome.reason == "reached target (-130.5, 130.5) mm"
    assert ctl.target == T00
    assert outcome.path == (
        RegionId.tile(0, 0),
        RegionId.inter_tile((0, 0), (0, 1)),
        RegionId.tile(0, 1),
        RegionId.inter_tile((0, 0), (0, 1)),
        RegionId.tile(0, 0),
    )


@pytest.mark.slow
async def test_4x4_interior_route_over_the_wire() -> None:
    geom = ArrayGeometry(rows=4, cols=4)
    (x1, y1), (x2, _), (_, y2) = (
        geom.tile_centre(1, 1),
        geom.tile_centre(1, 2),
        geom.tile_centre(2, 2),
    )
    pts = [(x1, y1), ((x1 + x2) / 2, y1), (x2, y1), (x2, (y1 + y2) / 2), (x2, y2)]
    segments: list[Seg] = [
        (3.0 + 2.0 * i - (3.0 if i == 0 else 2.0), 3.0 + 2.0 * i, p) for i, p in enumerate(pts)
    ]
    segments[-1] = (segments[-1][0], 30.0, pts[-1])
    buf = io.StringIO()
    async with VirtualArray(4, 4) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(4, 4))
        async with ReplayTracker(track(segments), speed=1.0) as tracker:
            ctl = Controller(RegionPartition(geom), (x2, y2))
            coord = Coordinator(client, tracker, ctl, geom, recorder=RunRecorder(buf))
            outcome = await coord.run(max_time_s=30.0)
        modes = {rc: va.agent(*rc).mode for rc in va.coords}
    assert outcome.reached
    assert outcome.path[0] == RegionId.tile(1, 1)
    assert outcome.path[-1] == RegionId.tile(2, 2)
    assert set(modes.values()) == {TileMode.SAFE_HOLD}
    lines = [json.loads(line) for line in buf.getvalue().splitlines()]
    moved = {
        tuple(ln["tile"]) for ln in lines if ln["kind"] == "pose_taken" and ln["requested"][1] > 0
    }
    # Only tiles of the blocks the route crosses ever tilt.
    assert moved <= {(1, 1), (1, 2), (2, 2)}
    assert (1, 1) in moved


async def test_run_twice_for_two_legs() -> None:
    # How sim.closed_loop drives a cycle: one run() per leg, set_target in between.
    geom = ArrayGeometry(rows=2, cols=2)
    async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(2, 2))
        async with ReplayTracker(track(THERE_AND_BACK), speed=1.0) as tracker:
            ctl = Controller(RegionPartition(geom), T01)
            coord = Coordinator(client, tracker, ctl, geom)
            first = await coord.run(max_time_s=14.0)
            modes_between = {rc: va.agent(*rc).mode for rc in ALL}
            ctl.set_target(T00, asyncio.get_running_loop().time())
            coord.path.clear()
            second = await coord.run(max_time_s=14.0)
    assert first.reached
    assert modes_between == dict.fromkeys(ALL, TileMode.SAFE_HOLD)
    assert second.reached
    assert second.path[-1] == RegionId.tile(0, 0)
    assert second.dead_tiles == ()


# ---------------------------------------------------------------- links dying mid-run

W_STRIP = (-130.5, 0.0)  # INTER_TILE((0,0),(1,0))
E_STRIP = (130.5, 0.0)  # INTER_TILE((0,1),(1,1))
CENTRE = (0.0, 0.0)
NORTH_STRIP = RegionId.inter_tile((0, 0), (0, 1))


def _cut_once(a: tuple[int, int], b: tuple[int, int], at: float, log: list[float]) -> Any:
    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        if not log and res.state.time >= at:
            log.append(res.state.time)
            va.cut(a, b)

    return on_tick


async def test_link_cut_mid_run_is_noticed_and_planned_around() -> None:
    # The object waits on TILE(0,0) while the north strip's link is cut, then follows
    # the detour the coordinator plans (west strip, centre, east strip) to TILE(0,1).
    cut_at: list[float] = []
    segments: list[Seg] = [
        (0.0, 6.0, T00),
        (6.0, 7.5, W_STRIP),
        (7.5, 9.0, CENTRE),
        (9.0, 10.5, E_STRIP),
        (10.5, 18.0, T01),
    ]
    outcome, lines, modes = await run_once(
        segments, T01, on_tick=_cut_once((0, 0), (0, 1), 1.3, cut_at), max_time_s=20.0
    )
    assert cut_at
    dead = [ln for ln in lines if ln.get("event") == "link_dead"]
    assert [ln["tiles"] for ln in dead] == [[[0, 0], [0, 1]]]
    noticed = dead[0]["t"]
    assert cut_at[0] < noticed < cut_at[0] + 4.0  # within a link poll of the tiles' timeout
    # Replanned at once, before the object moved: the new path avoids the cut strip.
    replans = [
        ln
        for ln in lines
        if ln.get("event") == "region_entered" and ln["reason"] == "weights changed"
    ]
    assert replans
    assert replans[0]["t"] < 6.0
    assert str(NORTH_STRIP) not in replans[0]["path"]
    assert replans[0]["path"][0] == "TILE(0,0)"
    assert replans[0]["path"][-1] == "TILE(0,1)"
    assert outcome.reached
    assert NORTH_STRIP not in outcome.path
    assert outcome.path[-1] == RegionId.tile(0, 1)
    assert outcome.dead_tiles == ()  # every tile still reached (routing detours)
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)


async def test_link_cut_mid_run_to_a_strip_target_stops_with_no_path() -> None:
    # The target is the strip whose link is cut: nothing else leads there.
    cut_at: list[float] = []
    outcome, lines, modes = await run_once(
        [(0.0, 20.0, T00)], STRIP, on_tick=_cut_once((0, 0), (0, 1), 1.3, cut_at)
    )
    assert cut_at
    assert outcome.phase is Phase.NO_PATH
    assert not outcome.reached
    assert "target region is blocked" in outcome.reason
    assert outcome.time_s < 8.0  # stopped as soon as the cut was noticed, not at the limit
    assert any(ln.get("event") == "link_dead" for ln in lines)
    assert outcome.dead_tiles == ()
    assert modes == dict.fromkeys(ALL, TileMode.SAFE_HOLD)


async def test_restored_link_is_unblocked() -> None:
    blocked: list[frozenset[RegionId]] = []

    async def on_tick(res: StepResult, va: VirtualArray, coord: Coordinator) -> None:
        t = res.state.time
        if 1.3 <= t < 1.32:
            va.cut((0, 0), (0, 1))
        if 5.0 <= t < 5.02:
            va.restore((0, 0), (0, 1))
        blocked.append(frozenset(coord.controller.planner.blocked))

    outcome, lines, _ = await run_once([(0.0, 20.0, T00)], T01, on_tick=on_tick, max_time_s=9.0)
    events = [ln["event"] for ln in lines if ln.get("event") in ("link_dead", "link_alive")]
    assert events == ["link_dead", "link_alive"]
    assert any(NORTH_STRIP in b for b in blocked)
    assert NORTH_STRIP not in blocked[-1]
    assert "time limit" in outcome.reason


async def test_link_polls_can_be_switched_off() -> None:
    # With link_poll_s=None the coordinator judges links at discovery only (the old
    # behaviour): the cut goes unnoticed and the plan keeps the strip.
    geom = ArrayGeometry(rows=2, cols=2)
    async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(2, 2))
        async with ReplayTracker(track([(0.0, 20.0, T00)]), speed=1.0) as tracker:
            ctl = Controller(RegionPartition(geom), T01)
            log: list[float] = []
            hook = _cut_once((0, 0), (0, 1), 1.3, log)
            coord = Coordinator(
                client, tracker, ctl, geom, link_poll_s=None, on_tick=lambda r: hook(r, va, coord)
            )
            await coord.run(max_time_s=5.0)
    assert log
    assert coord.dead_links == set()
    with pytest.raises(ValueError, match="link_poll_s"):
        Coordinator(client, tracker, ctl, geom, link_poll_s=0.0)
