"""The closed-loop simulation: the physics coupling on scripted poses (virtual time),
the cyclic task waypoints, spec validation, and one short end-to-end run with real
agents, bus, coordinator and physics."""

from __future__ import annotations

import asyncio
import dataclasses
import math

import numpy as np
import pytest

from sim.closed_loop import (
    ClosedLoopError,
    SimRunSpec,
    SurfaceLoop,
    _FellOff,
    _only_fell_off,
    cycle_targets,
    run_closed_loop,
    simulate,
)
from sim.physics import ObjectKind, ObjectState, Surface25D
from sim.tracking import GroundTruthTracker
from sim.virtual_time import run_virtual
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionId, RegionPartition

GEOM = ArrayGeometry(rows=2, cols=2)
NEUTRAL = (0.0, 0.0, 90.0)
T00, T01, T11, T10 = (-130.5, 130.5), (130.5, 130.5), (130.5, -130.5), (-130.5, -130.5)


class ScriptedPoses:
    """Every tile neutral; tile (0, 0) tilts toward +x (δ = 0) from ``tilt_at`` s,
    φ ramping up over ``ramp`` s (a jump would fling the object: the physics
    rightly feels the plate's acceleration)."""

    def __init__(self, tilt_at: float, phi: float = 0.15, ramp: float = 1.0) -> None:
        self.tilt_at = tilt_at
        self.phi = phi
        self.ramp = ramp
        self.calls: list[float] = []

    def __call__(self) -> np.ndarray:
        now = asyncio.get_running_loop().time()
        self.calls.append(now)
        now -= self.calls[0]  # script time: from the first read
        poses = np.empty((2, 2, 3))
        poses[...] = NEUTRAL
        if now >= self.tilt_at:
            # A cosine ramp: no velocity step at either end.
            frac = 0.5 - 0.5 * math.cos(math.pi * min(1.0, (now - self.tilt_at) / self.ramp))
            poses[0, 0] = (0.0, self.phi * frac, 90.0)
        return poses


async def drive(kind: str, duration: float, **kw: float) -> tuple[SurfaceLoop, ScriptedPoses]:
    physics = Surface25D(GEOM, seed=1)
    physics.place_object(kind, *T00)
    poses = ScriptedPoses(tilt_at=0.5)
    loop = SurfaceLoop(physics, poses, **kw)
    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(loop.run())
        await asyncio.sleep(duration)
        task.cancel()
    loop.advance(asyncio.get_running_loop().time())
    return loop, poses


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_physics_follows_the_loop_clock_and_the_poses() -> None:
    t0 = asyncio.get_running_loop().time()
    loop, poses = await drive("sphere", 1.5, pose_rate_hz=100.0, dt=1e-3)
    # Physics time is loop time since start, in whole 1 ms steps.
    assert loop.physics.time == pytest.approx(asyncio.get_running_loop().time() - t0, abs=1e-3)
    # Poses are read at the pose rate (plus the one at start), not every physics step.
    assert len(poses.calls) == pytest.approx(1 + 150, abs=2)
    gaps = np.diff(poses.calls)
    assert gaps == pytest.approx(0.01, abs=1e-6)
    traj = np.asarray(loop.trajectory)
    before = traj[traj[:, 0] < 0.5]
    after = traj[-1]
    # Flat plates: the sphere stays put; tilted toward +x: it rolls east, not sideways.
    assert np.abs(before[:, 1] - T00[0]).max() < 1e-6
    assert after[1] > T00[0] + 20.0
    assert after[2] == pytest.approx(T00[1], abs=1.0)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_same_script_same_trajectory() -> None:
    a, _ = await drive("sphere", 1.2)
    b, _ = await drive("sphere", 1.2)
    # The second run starts at a later loop time: equal up to float rounding.
    assert np.asarray(a.trajectory) == pytest.approx(np.asarray(b.trajectory), abs=1e-9)
    assert len(a.trajectory) == pytest.approx(1.2 * 20, abs=2)  # recorded at 20 Hz


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_a_sticking_cube_stays_on_a_gentle_tilt() -> None:
    # φ = 0.15 rad polar → plate tilt 0.3 rad (17.2°) under the mirror model,
    # inside the cube's friction angle (atan 0.35 = 19.3°): it must not slide.
    loop, _ = await drive("cube", 2.5)
    traj = np.asarray(loop.trajectory)
    x = traj[:, 1]
    assert x.max() - x.min() < 20.0  # rides with the moving plate (~16 mm)...
    held = x[traj[:, 0] > 1.6]  # ...and once the plate stops, stays where it is
    assert held.max() - held.min() < 0.1


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_tracker_sees_the_object_at_the_time_it_samples() -> None:
    physics = Surface25D(GEOM, seed=1)
    physics.place_object("sphere", *T00)
    loop = SurfaceLoop(physics, ScriptedPoses(tilt_at=0.0), pose_rate_hz=50.0)
    loop.start()
    await asyncio.sleep(0.333)
    # No pose-feeding task runs: reading the object still steps physics up to now.
    x, y, _z = loop.true_pose()
    assert physics.time == pytest.approx(0.333, abs=1e-3)
    async with GroundTruthTracker(loop.true_pose, rate_hz=120.0) as tracker:
        await asyncio.sleep(0.05)
        sample = tracker.latest()
    assert sample is not None
    assert sample.valid
    assert 0.333 + 0.04 <= physics.time <= 0.383 + 1e-9  # stepped to its last sample
    assert (x, y) == pytest.approx(T00, abs=1e-6)  # flat plates until the first update


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_feeding_runs_the_pose_task_for_the_body_only() -> None:
    physics = Surface25D(GEOM, seed=1)
    physics.place_object("puck", *T00)
    loop = SurfaceLoop(physics, ScriptedPoses(tilt_at=0.0), pose_rate_hz=50.0)
    started = asyncio.get_running_loop().time()
    async with loop.feeding() as t0:
        assert t0 == started == loop.t0
        await asyncio.sleep(0.2)
        fed = loop.pose_updates
    assert fed == 1 + 10  # the first poses at start, then one every 20 ms
    await asyncio.sleep(0.2)
    assert loop.pose_updates == fed  # the task is gone
    assert physics.time == pytest.approx(0.2, abs=0.021)


def test_bad_coupling_settings_are_refused_with_the_field_named() -> None:
    physics = Surface25D(GEOM)
    with pytest.raises(ClosedLoopError) as exc:
        SurfaceLoop(physics, lambda: np.zeros((2, 2, 3)), pose_rate_hz=0.0)
    assert exc.value.field == "pose_rate_hz"
    with pytest.raises(ClosedLoopError) as exc:
        SurfaceLoop(physics, lambda: np.zeros((2, 2, 3)), pose_rate_hz=100.0, dt=0.02)
    assert exc.value.field == "dt"  # a step longer than the pose period
    with pytest.raises(RuntimeError, match="not started"):
        SurfaceLoop(physics, lambda: np.zeros((2, 2, 3))).advance(1.0)


def test_cycle_targets() -> None:
    part = RegionPartition(GEOM)
    tiles = cycle_targets(part, "tiles", 3)
    assert tiles[:4] == [T01, T11, T10, T00]  # clockwise from the north-west tile
    assert len(tiles) == 12
    assert tiles[-1] == T00
    strips = cycle_targets(part, "material", 1)
    assert strips == [(130.5, 0.0), (0.0, -130.5), (-130.5, 0.0), (0.0, 130.5)]
    ring = cycle_targets(RegionPartition(ArrayGeometry(rows=3, cols=3)), "tiles", 1)
    assert len(ring) == 8  # the outer ring of a 3×3; the middle tile is not on it
    with pytest.raises(ClosedLoopError):
        cycle_targets(part, "tiles", 0)
    with pytest.raises(ClosedLoopError):
        cycle_targets(RegionPartition(ArrayGeometry(rows=1, cols=3)), "material", 1)


def test_spec_validation_names_what_is_wrong() -> None:
    with pytest.raises(ClosedLoopError) as exc:
        SimRunSpec(targets=((500.0, 0.0),)).validate()
    assert exc.value.field == "target"
    assert "x in [-205.5, 205.5]" in str(exc.value)
    with pytest.raises(ClosedLoopError) as exc:
        SimRunSpec(physics="bullet").validate()
    assert exc.value.field == "physics"
    with pytest.raises(ClosedLoopError):
        SimRunSpec(targets=()).validate()
    assert SimRunSpec(phi_meaning="plate_tilt").to_dict()["phi_meaning"] == "plate_tilt"


def test_fell_off_is_found_inside_task_group_wrapping() -> None:
    fell = _FellOff(np.array([210.0, 0.0, 20.0]))
    assert _only_fell_off(fell) is fell
    assert _only_fell_off(BaseExceptionGroup("x", [ExceptionGroup("y", [fell])])) is fell
    other = ValueError("boom")
    with pytest.raises(ExceptionGroup):
        _only_fell_off(ExceptionGroup("x", [fell, other]))
    with pytest.raises(ValueError, match="boom"):
        _only_fell_off(other)


def test_closed_loop_moves_the_puck_to_the_next_tile() -> None:
    """Real agents, bus, coordinator (over the wire protocol) and physics, in virtual time."""
    spec = SimRunSpec(
        object=ObjectKind.PUCK,
        start=T00,
        targets=(T01,),
        timeout_s=20.0,
        seed=3,
        phi_meaning="polar",  # the paper's reading: its 25° entries saturate
    )
    result = simulate(spec)
    assert result.reached, result.legs
    assert result.path == [
        str(RegionId.tile(0, 0)),
        str(RegionId.inter_tile((0, 0), (0, 1))),
        str(RegionId.tile(0, 1)),
    ]
    x, y, _ = result.final_position
    assert math.hypot(x - T01[0], y - T01[1]) <= 15.0 + 5.0  # reached, then laid flat
    traj = result.trajectory
    assert traj[0, 1:3] == pytest.approx(T00)
    assert traj[:, 0] == pytest.approx(np.sort(traj[:, 0]))
    # The object crossed the strip: it was seen between the two tiles.
    assert ((traj[:, 1] > -50) & (traj[:, 1] < 50)).any()
    assert 2.0 < result.time_s < 20.0
    # The polar reading's 25° entry is out of reach: the tile saturated it, and said so.
    assert result.saturated >= 1
    assert result.poses_taken > result.saturated
    kinds = [e["new"] for e in result.events if e.get("event") == "phase"]
    assert kinds[-1] == "REACHED"
    assert result.to_dict()["legs"][0]["reached"] is True


class FallsAt(Surface25D):
    """The 2.5D surface, except that the object is reported off it from ``t_fall`` s."""

    def __init__(self, t_fall: float) -> None:
        super().__init__(GEOM, seed=0)
        self.t_fall = t_fall

    def object_state(self) -> ObjectState:
        st = super().object_state()
        return dataclasses.replace(st, on_array=False) if st.time >= self.t_fall else st


def test_an_object_that_leaves_the_surface_ends_the_run_at_once() -> None:
    # The controller's static regions cannot tell; the simulator must stop the leg
    # instead of letting the coordinator push on until the timeout.
    spec = SimRunSpec(object=ObjectKind.PUCK, start=T00, targets=(T11, T10), timeout_s=30.0)
    result = run_virtual(lambda: run_closed_loop(spec, physics=FallsAt(2.0)))
    assert not result.reached
    assert [leg.phase for leg in result.legs] == ["FELL_OFF"]  # the second leg never starts
    assert "fell off the surface" in result.legs[0].reason
    assert 2.0 <= result.time_s < 2.5
