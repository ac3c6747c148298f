"""The manipulation state machine on scripted object tracks (virtual time: every
step is given its loop time, so seconds of behaviour run in milliseconds)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from tilenet.control import (
    TERMINAL_PHASES,
    TRANSITIONS,
    CommandKind,
    Controller,
    ControllerConfig,
    ControllerStateError,
    Event,
    Phase,
    StepResult,
    TargetError,
)
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import TrackingState, TrackSample

DT = 0.02
TILE00 = (-130.5, 130.5)  # centre of TILE(0,0) on a 2×2
STRIP_N = (0.0, 130.5)  # INTER_TILE((0,0),(0,1))
TILE01 = (130.5, 130.5)
TARGET = (140.0, 120.0)  # on TILE(0,1), 14 mm from its centre


def partition(rows: int = 2, cols: int = 2) -> RegionPartition:
    return RegionPartition(ArrayGeometry(rows=rows, cols=cols))


Segment = tuple[float, float, tuple[float, float] | str]


def run(
    ctl: Controller, segments: Sequence[Segment], *, t0: float = 0.0
) -> list[tuple[float, StepResult]]:
    """Step every DT through ``segments`` of (start, end, position | "lost" | "stale")."""
    out: list[tuple[float, StepResult]] = []
    for start, end, what in segments:
        n = round((end - start) / DT)
        for k in range(n):
            t = t0 + start + k * DT
            if what == "lost":
                res = ctl.step(t, TrackSample.lost(t), TrackingState.LOST)
            elif what == "stale":
                res = ctl.step(t, TrackSample(t - 1.0, 0.0, 0.0, 0.0), TrackingState.STALE)
            else:
                assert not isinstance(what, str)
                res = ctl.step(t, TrackSample(t, what[0], what[1], 25.0), TrackingState.OK)
            out.append((t, res))
    return out


def phases(trace: list[tuple[float, StepResult]]) -> list[tuple[float, Phase, Phase, Event]]:
    return [(c.time, c.old, c.new, c.event) for _, r in trace for c in r.changes]


def first_change(trace: list[tuple[float, StepResult]], new: Phase) -> float:
    for t, p_old, p_new, _ in phases(trace):
        if p_new is new and p_old is not new:
            return t
    raise AssertionError(f"never entered {new}: {phases(trace)}")


# ------------------------------------------------------------------ the table


def test_table_destinations_are_phases_or_resume() -> None:
    for phase, row in TRANSITIONS.items():
        for event, dest in row.items():
            assert dest is None or isinstance(dest, Phase), (phase, event)
    assert set(TRANSITIONS) == set(Phase)
    assert TRANSITIONS[Phase.OFF_ARRAY] == {}
    assert TRANSITIONS[Phase.TRACKING_LOST][Event.FOUND] is None
    for phase in TERMINAL_PHASES:
        assert Event.LOST not in TRANSITIONS[phase]


def test_illegal_event_raises_with_the_state() -> None:
    ctl = Controller(partition(), TARGET)
    with pytest.raises(ControllerStateError, match="can't handle event STUCK in phase STARTING"):
        ctl._fire(Event.STUCK, 0.0)


def test_target_off_the_array_is_refused() -> None:
    with pytest.raises(TargetError, match=r"off the array: expected x in \[-205.5, 205.5\]"):
        Controller(partition(), (500.0, 0.0))


# ------------------------------------------------------------------ dwell


def test_region_entry_needs_half_a_second() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 1.0, TILE00)])
    entries = [e for _, r in trace for e in r.entries]
    assert [e.region for e in entries] == [RegionId.tile(0, 0)]
    assert entries[0].time == pytest.approx(0.5)
    before = [r for t, r in trace if t < 0.5 - 1e-9]
    assert all(r.state.phase is Phase.STARTING and r.state.region is None for r in before)
    # Tiles wait at the neutral pose until the first region counts.
    assert all(np.allclose(r.commands.poses, (0.0, 0.0, 90.0)) for r in before)


def test_transient_visit_does_not_count() -> None:
    ctl = Controller(partition(), TARGET)
    cfg_tol = ctl.config.reach_tolerance_mm
    assert cfg_tol == 15.0
    # Settle on TILE(0,0), centre (1 s), then a 0.4 s excursion into the strip.
    trace = run(ctl, [(0.0, 2.0, TILE00), (2.0, 2.4, STRIP_N), (2.4, 3.0, TILE00)])
    entered = [e.region for _, r in trace for e in r.entries]
    assert entered == [RegionId.tile(0, 0)]
    assert trace[-1][1].state.region == RegionId.tile(0, 0)
    # While the strip was only a candidate, the state said so.
    mid = next(r for t, r in trace if t > 2.1)
    assert mid.state.candidate == RegionId.parse("INTER_TILE((0,0),(0,1))")
    assert mid.state.region == RegionId.tile(0, 0)


def test_dwell_is_configurable() -> None:
    ctl = Controller(partition(), TARGET, ControllerConfig(dwell_s=0.2))
    trace = run(ctl, [(0.0, 0.5, TILE00)])
    assert [e.time for _, r in trace for e in r.entries] == [pytest.approx(0.2)]


# ------------------------------------------------------------------ centring


def test_centring_tilts_the_tile_toward_the_centre() -> None:
    ctl = Controller(partition(), TARGET)
    off = (TILE00[0] + 40.0, TILE00[1] - 30.0)  # 50 mm south-east of the centre
    trace = run(ctl, [(0.0, 1.0, off)])
    res = trace[-1][1]
    assert res.state.phase is Phase.CENTRING
    delta, phi, r = res.commands.poses[0, 0]
    # Goal is north-west of the object: δ = atan2(30, −40).
    assert delta == pytest.approx(math.atan2(30.0, -40.0) % (2 * math.pi))
    assert 0 < phi <= ctl.config.centring.phi_max_rad
    assert r == ctl.config.centring.r_mm
    assert res.state.distance_mm == pytest.approx(50.0)
    others = [res.commands.poses[t] for t in ((0, 1), (1, 0), (1, 1))]
    assert all(np.allclose(p, (0.0, 0.0, 90.0)) for p in others)
    assert all(k == CommandKind.MOVE for k in res.commands.kinds.ravel())


def test_centred_after_one_second_within_15_mm() -> None:
    ctl = Controller(partition(), TARGET)
    near = (TILE00[0] + 10.0, TILE00[1])
    trace = run(ctl, [(0.0, 0.6, (TILE00[0] + 40.0, TILE00[1])), (0.6, 3.0, near)])
    t_moving = first_change(trace, Phase.MOVING)
    assert t_moving == pytest.approx(0.6 + 1.0)
    moving = next(r for t, r in trace if t >= t_moving)
    assert moving.state.next_region == RegionId.parse("INTER_TILE((0,0),(0,1))")


def test_leaving_the_tolerance_restarts_the_hold_clock() -> None:
    ctl = Controller(partition(), TARGET)
    near = (TILE00[0] + 10.0, TILE00[1])
    far = (TILE00[0] + 30.0, TILE00[1])
    trace = run(ctl, [(0.0, 1.4, near), (1.4, 1.5, far), (1.5, 4.0, near)])
    # In at 0.5, out at 1.4 (0.9 s: not enough), back at 1.5: centred at 2.5.
    assert first_change(trace, Phase.MOVING) == pytest.approx(2.5)


def test_centring_gives_up_after_its_timeout() -> None:
    cfg = ControllerConfig(centring_timeout_s=2.0)
    ctl = Controller(partition(), TARGET, cfg)
    trace = run(ctl, [(0.0, 4.0, (TILE00[0] + 40.0, TILE00[1]))])
    events = [(e, t) for t, _, new, e in phases(trace) if new is Phase.MOVING]
    assert events == [(Event.CENTRING_TIMEOUT, pytest.approx(2.5))]


def test_no_centring_when_disabled() -> None:
    ctl = Controller(partition(), TARGET, ControllerConfig(centre_on_tiles=False))
    trace = run(ctl, [(0.0, 0.6, TILE00)])
    assert phases(trace)[0][2] is Phase.MOVING


# ------------------------------------------------------------------ stuck → vibrate


def test_stuck_for_five_seconds_vibrates_every_tile() -> None:
    ctl = Controller(partition(), TARGET)
    # Centred by 1.5 s, then the object never leaves TILE(0,0).
    trace = run(ctl, [(0.0, 8.0, TILE00)])
    t_moving = first_change(trace, Phase.MOVING)
    t_vib = first_change(trace, Phase.VIBRATING)
    assert t_vib - t_moving == pytest.approx(5.0)
    moving = next(r for t, r in trace if t_moving <= t < t_vib).commands
    vib = trace[-1][1].commands
    assert vib.tiles_of(CommandKind.VIBRATE) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert np.array_equal(vib.poses, moving.poses)  # about the same poses
    assert (vib.vibrate_amplitude_mm, vib.vibrate_frequency_hz) == (10.0, 10.0)
    assert trace[-1][1].state.moving


def test_vibration_stops_when_the_object_moves_on() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 7.5, TILE00), (7.5, 8.5, STRIP_N)])
    assert trace[-1][1].state.phase is Phase.MOVING
    assert trace[-1][1].state.region == RegionId.parse("INTER_TILE((0,0),(0,1))")
    assert trace[-1][1].commands.tiles_of(CommandKind.VIBRATE) == []


# ------------------------------------------------------------------ reaching


def test_target_reached_within_15_mm_for_one_second() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 3.0, TILE01)])  # 14.0 mm from TARGET: inside 15
    t = first_change(trace, Phase.REACHED)
    assert t == pytest.approx(0.5 + 1.0)
    done = trace[-1][1]
    assert done.done
    assert np.allclose(done.commands.poses, (0.0, 0.0, 90.0))
    assert done.commands.tiles_of(CommandKind.MOVE) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_not_reached_at_16_mm() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 4.0, (TARGET[0] + 16.0, TARGET[1]))])
    assert trace[-1][1].state.phase is Phase.POSITIONING
    pose = trace[-1][1].commands.poses[0, 1]
    assert pose[0] == pytest.approx(math.pi)  # pushing west, toward the target
    assert pose[1] > 0


def test_target_in_the_material_is_reached_on_entry() -> None:
    ctl = Controller(partition(), STRIP_N)
    trace = run(ctl, [(0.0, 2.0, TILE00), (2.0, 3.0, STRIP_N)])
    assert first_change(trace, Phase.REACHED) == pytest.approx(2.5)


def test_set_target_after_reaching_replans() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 2.0, TILE01)])
    assert ctl.phase is Phase.REACHED
    ctl.set_target(TILE00, now=2.0)
    assert ctl.phase is Phase.CENTRING
    assert ctl.route is not None
    assert ctl.route.plan.path[-1] == RegionId.tile(0, 0)
    assert ctl.route.next == RegionId.parse("INTER_TILE((0,0),(0,1))")
    assert trace


def test_unexpected_region_replans() -> None:
    ctl = Controller(partition(), (130.5, -130.5))  # TILE(1,1)
    trace = run(ctl, [(0.0, 2.0, TILE00), (2.0, 3.0, (-130.5, 0.0))])
    entries = [e for _, r in trace for e in r.entries]
    assert entries[0].path[1] == RegionId.parse("INTER_TILE((0,0),(0,1))")
    west = entries[-1]
    assert west.region == RegionId.parse("INTER_TILE((0,0),(1,0))")
    assert west.replanned
    assert west.reason == "unexpected region"
    assert west.path[-1] == RegionId.tile(1, 1)


# ------------------------------------------------------------------ tracking lost, off array


def test_tracking_lost_holds_then_resumes() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 2.0, TILE00), (2.0, 3.0, "lost"), (3.0, 3.5, TILE00)])
    lost = [r for t, r in trace if 2.0 <= t < 3.0]
    assert all(r.state.phase is Phase.TRACKING_LOST for r in lost)
    assert all(
        r.commands.tiles_of(CommandKind.HOLD) == [(0, 0), (0, 1), (1, 0), (1, 1)] for r in lost
    )
    assert all(r.state.object_xy is None for r in lost)
    back = [c for _, r in trace for c in r.changes if c.event is Event.FOUND]
    assert len(back) == 1
    assert back[0].new is Phase.MOVING
    assert back[0].time == pytest.approx(3.0)
    last = trace[-1][1]
    assert last.state.phase is Phase.MOVING
    assert last.state.time_in_region == pytest.approx(0.48)  # clock restarted at 3.0
    assert last.commands.tiles_of(CommandKind.MOVE) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_stale_tracker_counts_as_lost() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 1.0, TILE00), (1.0, 1.2, "stale")])
    assert trace[-1][1].state.phase is Phase.TRACKING_LOST
    assert [c.detail for _, r in trace for c in r.changes if c.event is Event.LOST] == ["stale"]


def test_no_data_at_start_waits_without_losing() -> None:
    ctl = Controller(partition(), TARGET)
    res = ctl.step(0.0, None, TrackingState.NO_DATA)
    assert res.state.phase is Phase.STARTING
    assert res.changes == ()


def test_off_the_array_stops() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 1.0, TILE00), (1.0, 2.0, (300.0, 0.0)), (2.0, 3.0, TILE00)])
    t = first_change(trace, Phase.OFF_ARRAY)
    assert t == pytest.approx(1.5)
    after = [r for tt, r in trace if tt >= t]
    assert all(r.state.phase is Phase.OFF_ARRAY and r.done for r in after)
    assert all(
        r.commands.tiles_of(CommandKind.HOLD) == [(0, 0), (0, 1), (1, 0), (1, 1)] for r in after
    )


def test_brief_excursion_off_the_array_is_ignored() -> None:
    ctl = Controller(partition(), TARGET)
    trace = run(ctl, [(0.0, 1.0, TILE00), (1.0, 1.3, (300.0, 0.0)), (1.3, 2.0, TILE00)])
    assert all(new is not Phase.OFF_ARRAY for _, _, new, _ in phases(trace))


# ------------------------------------------------------------------ dead tiles


def test_dead_target_tile_means_no_path() -> None:
    ctl = Controller(partition(), TARGET)
    run(ctl, [(0.0, 1.0, TILE00)])
    blocked = ctl.set_faults([(0, 1)], now=1.0)
    assert RegionId.tile(0, 1) in blocked
    assert ctl.phase is Phase.NO_PATH
    assert ctl.no_path is not None
    assert ctl.no_path.target_blocked
    res = ctl.step(1.02, TrackSample(1.02, *TILE00, 25.0), TrackingState.OK)
    assert res.done
    assert res.commands.tiles_of(CommandKind.HOLD) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_dead_link_routes_around_its_strip() -> None:
    ctl = Controller(partition(3, 3), (0.0, 261.0))  # TILE(0,1) on a 3×3
    run(ctl, [(0.0, 0.6, (-261.0, 261.0))])  # TILE(0,0)
    assert ctl.route is not None
    assert ctl.route.next == RegionId.parse("INTER_TILE((0,0),(0,1))")
    ctl.set_faults([], [((0, 0), (0, 1))], now=0.6)
    assert ctl.route.next == RegionId.parse("INTER_TILE((0,0),(1,0))")
    assert ctl.phase is Phase.CENTRING
