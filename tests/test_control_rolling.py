"""The rolling controller (tilenet.control.rolling): its moves as plate slopes,
its own dwell, stuck time and region costs, and its velocity estimate, on
scripted tracks (virtual time: every step is given its loop time)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tilenet.control import (
    DEFAULT_CONTROLLER,
    ControllerConfig,
    ControllerContext,
    ObjectController,
    available_controllers,
    controller_name_for,
    make_controller,
)
from tilenet.control.commands import CommandKind
from tilenet.control.registry import ROLLING_CONTROLLER
from tilenet.control.rolling import RollingController, RollingGains
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import TrackingState, TrackSample

DT = 0.02
PART = RegionPartition(ArrayGeometry(rows=2, cols=2))
CENTRE = RegionId.centre(0, 0)
N_STRIP = RegionId.inter_tile((0, 0), (0, 1))
E_STRIP = RegionId.inter_tile((0, 1), (1, 1))
T00 = RegionId.tile(0, 0)
STRIP_N_XY = PART.region(N_STRIP).centre
CENTRE_XY = PART.region(CENTRE).centre
E_XY = PART.region(E_STRIP).centre


def slope(ctl: RollingController, pose: np.ndarray) -> tuple[float, float, float]:
    """(plate slope rad, downhill direction rad, r mm) of a wire pose."""
    delta, phi, r = (float(v) for v in pose)
    tilt = 2 * phi if ctl.pose_map.plate_model == "mirror" else phi
    return tilt, delta % (2 * math.pi), r


def angle_close(a: float, b: float) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) < 1e-9


def hold(ctl: RollingController, xy: tuple[float, float], t0: float, t1: float) -> float:
    t = t0
    while t < t1 - 1e-9:
        ctl.step(t, TrackSample(t, xy[0], xy[1], 25.0), TrackingState.OK)
        t += DT
    return t


def test_return_is_a_funnel_toward_the_centre() -> None:
    g = RollingGains()
    ctl = RollingController(PART, E_XY, ControllerConfig(), gains=g)
    poses = ctl.transition_commands(N_STRIP, CENTRE, vibrate=False).poses
    for tile in CENTRE.tiles:
        tilt, downhill, r = slope(ctl, poses[tile])
        tc = PART.region(RegionId.tile(*tile)).centre
        toward = math.atan2(CENTRE_XY[1] - tc[1], CENTRE_XY[0] - tc[0])
        assert tilt == pytest.approx(g.return_rad)
        assert angle_close(downhill, toward)
        assert r == pytest.approx(90.0)


def test_drive_ramps_up_lowers_the_strip_and_brakes_toward_the_centre() -> None:
    g = RollingGains(drive_ramp_s=2.0)
    ctl = RollingController(PART, E_XY, ControllerConfig(), gains=g)
    t = hold(ctl, CENTRE_XY, 0.0, 1.0)  # confirmed in the centre: moving toward E
    assert ctl.confirmed == CENTRE
    t = hold(ctl, CENTRE_XY, t, t + 0.5)
    early = ctl.transition_commands(CENTRE, E_STRIP, vibrate=False).poses
    hold(ctl, CENTRE_XY, t, t + 2.0)
    full = ctl.transition_commands(CENTRE, E_STRIP, vibrate=False).poses
    east = 0.0
    for tile in CENTRE.tiles:
        tilt, downhill, r = slope(ctl, full[tile])
        if tile in E_STRIP.tiles:
            assert r == pytest.approx(g.drive_r_mm)
            assert tilt == pytest.approx(g.drive_brake_rad)
            assert angle_close(downhill, east + math.pi)  # down toward the centre
            tilt_early, _, r_early = slope(ctl, early[tile])
            assert 0 < tilt_early < tilt
            assert g.drive_r_mm < r_early < 90.0
        else:
            assert r == pytest.approx(90.0)
            assert tilt == pytest.approx(g.drive_push_rad)
            assert angle_close(downhill, east)  # down toward the strip


def test_into_a_strip_is_a_trough_and_onto_a_tile_brakes() -> None:
    g = RollingGains(drive_ramp_s=0.0)
    ctl = RollingController(PART, E_XY, ControllerConfig(), gains=g)
    trough = ctl.transition_commands(T00, N_STRIP, vibrate=False).poses
    for tile in N_STRIP.tiles:
        tilt, downhill, _ = slope(ctl, trough[tile])
        tc = PART.region(RegionId.tile(*tile)).centre
        across = math.atan2(STRIP_N_XY[1] - tc[1], STRIP_N_XY[0] - tc[0])
        # Down toward the strip, and along it toward the array's middle (south).
        want_x = g.trough_rad * math.cos(across)
        want_y = g.trough_rad * math.sin(across) - g.trough_hold_rad
        assert tilt == pytest.approx(math.hypot(want_x, want_y))
        assert angle_close(downhill, math.atan2(want_y, want_x))
    for tile in ((1, 0), (1, 1)):
        assert slope(ctl, trough[tile])[0] == pytest.approx(0.0)
    onto = ctl.transition_commands(N_STRIP, RegionId.tile(0, 1), vibrate=False).poses
    tilt, downhill, r = slope(ctl, onto[0, 1])
    assert r == pytest.approx(g.climb_r_mm)
    assert tilt == pytest.approx(g.climb_brake_rad)
    assert angle_close(downhill, math.pi)  # down toward the strip, west of it
    tilt, downhill, r = slope(ctl, onto[0, 0])
    assert tilt == pytest.approx(g.climb_push_rad)
    assert angle_close(downhill, 0.0)


def test_vibrating_moves_are_at_full_level() -> None:
    g = RollingGains(drive_ramp_s=10.0)
    ctl = RollingController(PART, E_XY, ControllerConfig(), gains=g)
    vib = ctl.transition_commands(CENTRE, E_STRIP, vibrate=True)
    tilt, _, r = slope(ctl, vib.poses[0, 1])
    assert r == pytest.approx(g.drive_r_mm)
    assert tilt == pytest.approx(g.drive_brake_rad)
    # ... and they do vibrate (rule 4's amplitude and frequency, about those poses).
    cfg = ctl.config
    assert (vib.kinds == CommandKind.VIBRATE).all()
    assert (vib.vibrate_amplitude_mm, vib.vibrate_frequency_hz) == (
        cfg.vibrate_amplitude_mm,
        cfg.vibrate_frequency_hz,
    )
    assert vib.label == f"vibrate roll {CENTRE}→{E_STRIP}"


def test_own_dwell_stuck_time_and_costs() -> None:
    g = RollingGains(strip_dwell_s=0.1, stuck_s=2.0, tile_entry_cost=7.0)
    cfg = ControllerConfig()
    ctl = RollingController(PART, E_XY, cfg, gains=g)
    assert ctl.dwell_s(N_STRIP) == pytest.approx(0.1)
    assert ctl.dwell_s(CENTRE) == pytest.approx(cfg.dwell_s)
    assert ctl.config.stuck_s == pytest.approx(2.0)
    # A strip entered for 0.12 s counts (a slider's 0.5 s dwell would not).
    t = hold(ctl, STRIP_N_XY, 0.0, 0.14)
    assert ctl.confirmed == N_STRIP
    paper = RollingController(PART, E_XY, cfg, gains=RollingGains(tile_entry_cost=1.0))
    # Strip → tile is dearer by the cost factor: the route stays in the material.
    assert ctl.planner.plan(N_STRIP, E_STRIP).cost == pytest.approx(
        paper.planner.plan(N_STRIP, E_STRIP).cost
    )
    assert (
        ctl.planner.plan(N_STRIP, RegionId.tile(0, 1)).cost
        > paper.planner.plan(N_STRIP, RegionId.tile(0, 1)).cost
    )
    del t


def test_velocity_from_the_recent_track() -> None:
    ctl = RollingController(PART, E_XY, ControllerConfig())
    t = 0.0
    for k in range(20):
        t = k * DT
        ctl.step(t, TrackSample(t, 10.0 + 50.0 * t, -20.0 * t, 25.0), TrackingState.OK)
    vx, vy = ctl.velocity()
    assert vx == pytest.approx(50.0)
    assert vy == pytest.approx(-20.0)
    # A lost sample is not a position.
    ctl.step(t + DT, TrackSample.lost(t + DT), TrackingState.LOST)
    assert ctl.velocity() == pytest.approx((50.0, -20.0))


def test_a_rolling_kind_gets_the_rolling_controller_by_default() -> None:
    geom = ArrayGeometry(rows=2, cols=2)
    ball = ControllerContext.build(geom, "sphere", E_XY)
    cube = ControllerContext.build(geom, "cube", E_XY)
    assert controller_name_for("sphere") == ROLLING_CONTROLLER
    assert controller_name_for("cube") == DEFAULT_CONTROLLER
    assert controller_name_for("sphere", "paper") == DEFAULT_CONTROLLER
    assert controller_name_for("sphere", None, {"default": "paper"}) == DEFAULT_CONTROLLER
    built = make_controller(ball, controller_name_for("sphere"))
    assert isinstance(built, RollingController)
    assert isinstance(built, ObjectController)
    assert not isinstance(make_controller(cube, controller_name_for("cube")), RollingController)
    assert available_controllers()[ROLLING_CONTROLLER] == (
        "tilenet.control.rolling:rolling_controller"
    )
