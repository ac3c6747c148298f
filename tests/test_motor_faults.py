"""Motor fault detection (tilenet.agent.motor_faults) and the simulated motors' injected faults."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from agent_harness import Host, enumerate_array
from hypothesis import given
from hypothesis import strategies as st

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.enums import Fault, MotorFaultKind, NackCode, TileMode
from sim.motors import SimMotorDriver, SimMotors
from sim.motors_faults import parse_kind
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.agent import AgentFaults, TileAgent
from tilenet.agent.motor_faults import (
    MOTOR_FAULT_LIMITS,
    NO_JOINT,
    MotorFaultLimits,
    MotorWatch,
    encoder_implausible,
    stall_step,
)
from tilenet.motor_driver import ENCODER_LSB

T00 = fp.tile_address(0, 0)
LIM = MOTOR_FAULT_LIMITS
THETA_MAX = 7 * math.pi / 18
PERIOD = 1 / 250
Vec3 = tuple[float, float, float]


def _always() -> bool:
    return True


# --------------------------------------------------------------------------- the pure rules


def test_the_jump_bound_is_the_mechanism_speed_times_the_interval_plus_two_counts() -> None:
    bound = LIM.max_joint_speed * PERIOD + 2 * ENCODER_LSB
    assert not encoder_implausible(0.5, 0.5 + bound * 0.999, PERIOD, LIM)
    assert encoder_implausible(0.5, 0.5 + bound * 1.001, PERIOD, LIM)
    assert encoder_implausible(0.5, 0.5 - bound * 1.001, PERIOD, LIM)
    # A late tick widens the bound instead of tripping.
    assert not encoder_implausible(0.5, 0.5 + 1.9 * bound, 2 * PERIOD, LIM)
    # Bits 9..13 of a 14-bit count (≥ 512 counts) are caught on the first tick at 250 Hz.
    assert encoder_implausible(0.5, 0.5 + 512 * ENCODER_LSB, PERIOD, LIM)


def test_an_invalid_reading_is_a_fault_and_the_first_reading_is_not_a_jump() -> None:
    assert encoder_implausible(None, math.nan, PERIOD, LIM)
    assert encoder_implausible(0.1, math.inf, PERIOD, LIM)
    assert not encoder_implausible(None, 3.0, PERIOD, LIM)


def test_a_jump_across_the_wrap_is_measured_the_short_way() -> None:
    # Raw mode readings wrap at ±π: −π + ε after π − ε is a 2ε step, not 2π.
    assert not encoder_implausible(math.pi - 0.01, -math.pi + 0.01, PERIOD, LIM)


@given(
    st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=50),
    st.floats(-3.0, 3.0),
    st.floats(1e-4, 0.1),
)
def test_a_leg_moving_within_the_mechanism_speed_never_trips_the_encoder_rule(
    fractions: list[float], start: float, dt: float
) -> None:
    step = LIM.max_joint_speed * dt
    theta = start
    for f in fractions:
        nxt = theta + f * step
        wrapped = (nxt + math.pi) % (2 * math.pi) - math.pi
        assert not encoder_implausible(
            (theta + math.pi) % (2 * math.pi) - math.pi, wrapped, dt, LIM
        )
        theta = nxt


def test_the_stall_rule_trips_after_stall_time_above_the_bound_only() -> None:
    over, stalled = stall_step(None, 0.5, 0.5 + LIM.stall_error * 0.99, 0.0, LIM)
    assert (over, stalled) == (None, False)
    over, stalled = stall_step(None, 0.5, 0.5 + LIM.stall_error * 1.01, 1.0, LIM)
    assert (over, stalled) == (1.0, False)
    over, stalled = stall_step(over, 0.5, 0.3, 1.0 + LIM.stall_time * 0.99, LIM)
    assert (over, stalled) == (1.0, False)
    over, stalled = stall_step(over, 0.5, 0.3, 1.0 + LIM.stall_time + 1e-9, LIM)
    assert stalled
    # Back within the bound: the timer restarts.
    assert stall_step(1.0, 0.5, 0.5, 1.1, LIM) == (None, False)


def test_the_watch_latches_reports_the_leg_and_resumes_only_when_the_cause_is_gone() -> None:
    w = MotorWatch()
    assert w.check((0.1, 0.2, 0.3), (0.1, 0.2, 0.3), 0.0, _always) is Fault.NONE
    assert w.check((0.1, 0.2, 0.3), (0.1, math.nan, 0.3), PERIOD, _always) is Fault.ENCODER
    assert (w.fault, w.joint, w.trips) == (Fault.ENCODER, 1, 1)
    assert w.last_reading == (0.1, 0.2, 0.3)  # never an invalid value
    assert w.check((0.1, 0.2, 0.3), (0.1, 0.2, 0.3), 2 * PERIOD, _always) is Fault.NONE  # latched
    held = (0.1, 0.2, 0.3)
    assert not w.resume((0.1, math.nan, 0.3), held, 3 * PERIOD)
    assert not w.resume((0.1, 0.2 + math.pi / 2, 0.3), held, 3 * PERIOD)  # still offset
    assert w.fault is Fault.ENCODER
    assert w.resume((0.1, 0.25, 0.3), held, 4 * PERIOD)  # agrees again with the hold
    assert (w.fault, w.joint) == (Fault.NONE, NO_JOINT)
    assert w.check((0.1, 0.25, 0.3), (0.1, 0.25, 0.3), 5 * PERIOD, _always) is Fault.NONE
    # A stall always clears at Resume: the tile holds where the leg is.
    w.fault = Fault.MOTOR
    assert w.resume((0.5, 0.5, 0.5), held, 6 * PERIOD)


def _reference_check(
    w: MotorWatch,
    commanded: Vec3,
    reading: Vec3,
    now: float,
) -> Fault:
    """MotorWatch.check written leg by leg from the two pure rules (energised motors)."""
    if w.fault:
        return Fault.NONE
    dt = now - w.last_time
    for i in range(3):
        last = None if w.last_reading is None else w.last_reading[i]
        if encoder_implausible(last, reading[i], dt, w.limits):
            w.fault, w.joint, w.over_since = Fault.ENCODER, i, [None, None, None]
            return Fault.ENCODER
    w.last_reading, w.last_time = reading, now
    for i in range(3):
        w.over_since[i], stalled = stall_step(
            w.over_since[i], commanded[i], reading[i], now, w.limits
        )
        if stalled:
            w.fault, w.joint, w.over_since = Fault.MOTOR, i, [None, None, None]
            return Fault.MOTOR
    return Fault.NONE


@given(st.integers(0, 2**32 - 1), st.floats(-math.pi, math.pi))
def test_the_watch_decides_as_the_two_rules_leg_by_leg(seed: int, start: float) -> None:
    # check() decides the usual period in one fused call; every verdict, latched
    # leg and kept state must be those of the per-leg rules, near both bounds
    # and across the ±π wrap. A seeded walk (not hypothesis' own floats, which
    # favour the ends of a range and so rarely land just past a bound).
    rng = np.random.default_rng(seed)
    fast, slow = MotorWatch(), MotorWatch()
    now = 0.0
    legs = [start, start, start]
    for _ in range(200):
        dt = float(rng.uniform(0.0, 0.02))
        now += dt
        jump = LIM.max_joint_speed * dt + LIM.encoder_slack
        steps = rng.uniform(-1.2, 1.2, 3) * jump  # beyond ±1: an encoder jump
        errors = (rng.uniform(-1.5, 1.5, 3) * LIM.stall_error).tolist()  # beyond ±1: a stall
        legs = [
            (x + d + math.pi) % (2 * math.pi) - math.pi
            for x, d in zip(legs, steps.tolist(), strict=True)
        ]
        commanded = (legs[0] + errors[0], legs[1] + errors[1], legs[2] + errors[2])
        if rng.random() < 0.02:
            legs[int(rng.integers(3))] = math.nan if rng.random() < 0.5 else math.inf
        reading = (legs[0], legs[1], legs[2])
        assert fast.check(commanded, reading, now, _always) is _reference_check(
            slow, commanded, reading, now
        )
        assert (fast.fault, fast.joint, fast.last_reading, fast.last_time, fast.over_since) == (
            slow.fault,
            slow.joint,
            slow.last_reading,
            slow.last_time,
            slow.over_since,
        )
        if fast.fault:  # both latched alike: resume both from here
            fast.fault = slow.fault = Fault.NONE
            legs = [x if math.isfinite(x) else start for x in legs]


def test_a_stall_is_not_reported_while_the_motors_are_unpowered() -> None:
    w = MotorWatch()
    t = 0.0
    while t < 1.0:
        assert w.check((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), t, lambda: False) is Fault.NONE
        t += PERIOD
    for _ in range(int(LIM.stall_time / PERIOD) + 2):
        t += PERIOD
        fault = w.check((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), t, _always)
        if fault:
            break
    assert (fault, w.joint) == (Fault.MOTOR, 0)


def test_limits_reject_non_positive_values() -> None:
    with pytest.raises(ValueError, match="stall_time"):
        MotorFaultLimits(stall_time=0.0)
    assert math.isinf(LIM.without_stall_detection().stall_time)


# --------------------------------------------------------------------------- simulated motors


def test_injected_encoder_faults_falsify_the_readings_only() -> None:
    drv = SimMotorDriver(SimMotors(3, start_angles=[0.2, 0.3, 0.4]))
    drv.energise(True, 0.0)
    before = drv.read_angles(0.0).copy()
    drv.inject_encoder_fault(1)
    drv.inject_encoder_fault(2, MotorFaultKind.ENCODER_JUMP)
    got = drv.read_angles(0.01)
    assert got[0] == pytest.approx(before[0], abs=ENCODER_LSB)
    assert math.isnan(got[1])
    assert got[2] == pytest.approx(before[2] + math.pi / 2, abs=ENCODER_LSB)
    assert np.allclose(drv.true_angles(0.01), [0.2, 0.3, 0.4], atol=1e-3)
    drv.clear_motor_faults()
    assert np.allclose(drv.read_angles(0.02), before, atol=2 * ENCODER_LSB)
    with pytest.raises(ValueError, match="joint"):
        drv.inject_stall(3)
    with pytest.raises(ValueError, match="expected ENCODER_INVALID or ENCODER_JUMP"):
        drv.inject_encoder_fault(0, MotorFaultKind.STALL)


def test_a_jammed_leg_stays_where_it_was_whatever_it_is_told() -> None:
    drv = SimMotorDriver(SimMotors(3, start_angles=[0.2, 0.3, 0.4]))
    drv.energise(True, 0.0)
    drv.inject_stall(0)
    t = 0.0
    for _ in range(500):  # 2 s of commands to 0.8 rad on every leg
        t += PERIOD
        drv.command(np.array([0.8, 0.8, 0.8]), np.zeros(3), t)
    q = drv.true_angles(t)
    assert abs(q[0] - 0.2) < 3 * ENCODER_LSB
    assert np.allclose(q[1:], 0.8, atol=3 * ENCODER_LSB)


def test_fault_kind_names_parse_and_a_bad_one_says_the_choices() -> None:
    assert parse_kind("stall") is MotorFaultKind.STALL
    assert parse_kind("Encoder") is MotorFaultKind.ENCODER_INVALID
    assert parse_kind("encoder-jump") is MotorFaultKind.ENCODER_JUMP
    with pytest.raises(ValueError, match=r"expected one of encoder, .* got 'jam'"):
        parse_kind("jam")


# --------------------------------------------------------------------------- the agent


def _recording(agent: TileAgent, errors: list[float]) -> None:
    """Wrap the agent's tick to record the largest following error per period (rad)."""
    original = agent._tick

    def tick(now: float) -> None:
        original(now)
        sp, meas = agent.state.setpoint, agent.state.measured
        assert sp is not None
        errors.append(float(np.max(np.abs(sp.theta - meas))))

    agent._tick = tick


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_normal_full_range_moves_stay_far_below_the_stall_bound() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        errors: list[float] = []
        _recording(agent, errors)
        for theta in ((THETA_MAX,) * 3, (0.0,) * 3, (THETA_MAX, 0.0, THETA_MAX / 2)):
            await host.request(m.SetJointAngles(theta), T00)
            await asyncio.sleep(3.0)
        assert agent.state.motor.fault is Fault.NONE
        assert max(errors) < LIM.stall_error / 5


async def _move_and_jam(host: Host, va: VirtualArray) -> None:
    """Start a full-range move, jam leg 2 a little later."""
    await host.request(m.SetJointAngles((THETA_MAX, THETA_MAX, THETA_MAX)), T00)
    await asyncio.sleep(0.3)
    va.drivers[(0, 0)].inject_stall(2)


@pytest.mark.asyncio
@pytest.mark.looptime
@pytest.mark.parametrize("faulty", [False, True])
async def test_a_stall_latches_safe_hold_with_the_motor_bit_until_resume(faulty: bool) -> None:
    cfg = VirtualArrayConfig(all_faults=AgentFaults(never_detect_stall=faulty))
    async with VirtualArray(1, 1, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        await _move_and_jam(host, va)
        await asyncio.sleep(1.0)
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        if faulty:  # the variant the conformance case catches
            assert not state.faults & Fault.MOTOR
            return
        assert state.faults & Fault.MOTOR
        assert state.mode is TileMode.SAFE_HOLD
        watch = agent.state.motor
        assert watch.joint == 2
        reply = await host.request(m.SetPose(0.0, 0.0, 90.0), T00)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.LATCHED
        # Holding the measured angles: the jammed leg is not pushed further.
        held = agent.state.generator.target  # type: ignore[union-attr]
        assert abs(held[2] - agent.state.measured[2]) < 0.02
        va.drivers[(0, 0)].clear_motor_faults()
        assert isinstance((await host.request(m.Resume(), T00)).body, m.Ack)
        reply = await host.request(m.SetJointAngles((0.1, 0.1, 0.1)), T00)
        assert isinstance(reply.body, m.Ack)
        await asyncio.sleep(2.0)
        assert np.allclose(agent.state.measured, 0.1, atol=3 * ENCODER_LSB)
        assert agent.state.motor.fault is Fault.NONE


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_a_stall_trips_within_stall_time_after_the_error_passes_the_bound() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        trip_time: list[float] = []
        original = agent._tick

        def tick(now: float) -> None:
            original(now)
            if agent.state.motor.fault and not trip_time:
                trip_time.append(now)

        agent._tick = tick
        await host.request(m.SetJointAngles((THETA_MAX, THETA_MAX, THETA_MAX)), T00)
        await asyncio.sleep(0.05)
        jammed_at = asyncio.get_running_loop().time()
        va.drivers[(0, 0)].inject_stall(0)
        await asyncio.sleep(2.0)
        assert trip_time
        delay = trip_time[0] - jammed_at
        # The setpoint runs away from the jammed leg at ≤ the move's peak speed
        # (≈ 1.8 rad/s for this move): the bound is crossed after ≥ 55 ms, and the
        # trip follows stall_time later (+ one period).
        assert LIM.stall_time < delay < LIM.stall_time + 0.6


@pytest.mark.asyncio
@pytest.mark.looptime
@pytest.mark.parametrize("kind", [MotorFaultKind.ENCODER_INVALID, MotorFaultKind.ENCODER_JUMP])
@pytest.mark.parametrize("shape", [(1, 1), (2, 3)])  # 3 motors: scalar bank; 18: vector bank
async def test_an_encoder_fault_latches_at_once_and_reports_only_valid_angles(
    kind: MotorFaultKind, shape: tuple[int, int]
) -> None:
    async with VirtualArray(*shape) as va, Host(va.host) as host:
        await enumerate_array(host, *shape)
        agent = va.agent(0, 0)
        await asyncio.sleep(0.02)
        # Asleep, at rest: only the injection itself can wake the tile this soon.
        assert va.ticker is not None
        assert va.ticker.is_asleep(id(agent))
        before = agent.state.measured.copy()
        va.drivers[(0, 0)].inject_encoder_fault(1, kind)
        await asyncio.sleep(2 * PERIOD)
        assert (agent.state.motor.fault, agent.state.motor.joint) == (Fault.ENCODER, 1)
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        assert state.faults & Fault.ENCODER
        assert state.mode is TileMode.SAFE_HOLD
        assert np.allclose(state.joint_measured, before, atol=3 * ENCODER_LSB)
        # The leg held still: the motor did not chase the bad reading.
        true = va.drivers[(0, 0)].true_angles(asyncio.get_running_loop().time())
        assert np.allclose(true, before, atol=3 * ENCODER_LSB)
        # Still faulty: Resume is acknowledged, the fault stays.
        assert isinstance((await host.request(m.Resume(), T00)).body, m.Ack)
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        assert state.faults & Fault.ENCODER
        va.drivers[(0, 0)].clear_motor_faults()
        assert isinstance((await host.request(m.Resume(), T00)).body, m.Ack)
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        assert not state.faults & (Fault.ENCODER | Fault.MOTOR)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_a_new_calibration_moves_every_reading_without_an_encoder_fault() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        reply = await host.request(m.SetCalibration((4096, 8192, 100), (True, False, True)), T00)
        assert isinstance(reply.body, m.Ack)
        await asyncio.sleep(0.5)
        assert agent.state.motor.fault is Fault.NONE
        assert agent.state.motor.trips == 0


def test_motor_faults_from_the_virtual_array_config_reach_the_drivers() -> None:
    cfg = VirtualArrayConfig(motor_faults=(((0, 1), 2, MotorFaultKind.STALL),))
    va = VirtualArray(1, 2, cfg)
    assert va.drivers[(0, 1)].injected.stalled == {2}
    assert not va.drivers[(0, 0)].injected.any
    with pytest.raises(ValueError, match=r"motor fault on tile \(3, 3\)"):
        VirtualArray(1, 2, VirtualArrayConfig(motor_faults=(((3, 3), 0, MotorFaultKind.STALL),)))
