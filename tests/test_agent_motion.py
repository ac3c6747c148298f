"""Motion commands of one tile over the wire: pose, joints, saturation, duplicates,
heartbeat watchdog, emergency stop."""

from __future__ import annotations

import asyncio
import itertools
import math

import numpy as np
import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.enums import Fault, NackCode, TileMode
from firmware_proto.header import Flags
from sim.motors import SimMotorDriver, SimMotors
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.agent import AgentFaults, TileAgent
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import joint_angles_from_pose
from tilenet.motor_driver import ENCODER_LSB

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]

T00 = fp.tile_address(0, 0)
T01 = fp.tile_address(0, 1)


def _rotated_pair() -> VirtualArrayConfig:
    """1×2: tile (0, 1) mounted a quarter turn CCW."""
    return VirtualArrayConfig(array=ArrayGeometry(rows=1, cols=2).with_yaws({(0, 1): 1}))


async def _settle(agent: TileAgent, extra: float = 1.0) -> None:
    gen = agent.state.generator
    assert gen is not None
    await asyncio.sleep(max(0.0, gen.arrival_time() - asyncio.get_running_loop().time()) + extra)


@pytest.mark.parametrize("tile", [(0, 0), (0, 1)])
async def test_set_pose_is_reached_in_the_tile_frame(tile: tuple[int, int]) -> None:
    async with VirtualArray(1, 2, _rotated_pair()) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        agent = va.agent(*tile)
        delta, phi, r = 0.3, 0.12, 100.0
        reply = await host.request(m.SetPose(delta, phi, r), fp.tile_address(*tile))
        body = reply.body
        assert isinstance(body, m.PoseTaken)
        sent = m.SetPose(delta, phi, r)
        assert (body.delta, body.phi, body.r, body.saturated) == (
            sent.delta,
            sent.phi,
            sent.r,
            False,
        )
        await _settle(agent)
        # IK in the tile's own frame: δ_tile = δ_array − yaw.
        expected = joint_angles_from_pose(sent.delta - agent.state.yaw, sent.phi, sent.r).theta
        measured = agent.driver.read_angles(asyncio.get_running_loop().time())
        assert np.all(np.abs(measured - expected) <= 2 * ENCODER_LSB), (measured, expected)
        state = (await host.request(m.GetState(), fp.tile_address(*tile))).body
        assert isinstance(state, m.StateReport)
        assert state.mode is TileMode.IDLE
        assert not state.moving
        assert math.isclose(state.r, r, abs_tol=0.5)
        assert math.isclose(state.phi, phi, abs_tol=0.01)
        assert math.isclose(
            (state.delta - delta + math.pi) % (2 * math.pi) - math.pi, 0, abs_tol=0.05
        )


async def test_unreachable_pose_is_rejected_and_nothing_moves() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        before = agent.state.generator.target.copy()  # type: ignore[union-attr]
        reply = await host.request(m.SetPose(0.0, 5 * math.pi / 36, 90.0), T00)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.UNREACHABLE_POSE
        reply = await host.request(m.SetPose(0.0, 0.0, 300.0), T00)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.UNREACHABLE_POSE
        await asyncio.sleep(0.2)
        assert np.array_equal(agent.state.generator.target, before)  # type: ignore[union-attr]
        assert not agent.state.setpoint.moving  # type: ignore[union-attr]


@pytest.mark.parametrize("tile", [(0, 0), (0, 1)])
async def test_saturation_keeps_delta_and_r_and_lowers_phi(tile: tuple[int, int]) -> None:
    async with VirtualArray(1, 2, _rotated_pair()) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        req = m.SetPose(0.0, 5 * math.pi / 36, 90.0, saturate=True)
        reply = await host.request(req, fp.tile_address(*tile))
        body = reply.body
        assert isinstance(body, m.PoseTaken)
        assert body.saturated
        assert body.delta == req.delta
        assert body.r == req.r
        assert 0.0 < body.phi < req.phi
        agent = va.agent(*tile)
        # The reported pose is reachable in the tile frame and is what the motors go to.
        sol = joint_angles_from_pose(body.delta - agent.state.yaw, body.phi, body.r)
        assert bool(sol.ok)
        assert np.allclose(agent.state.generator.target, sol.theta, atol=1e-5)  # type: ignore[union-attr]
        state = (await host.request(m.GetState(), fp.tile_address(*tile))).body
        assert isinstance(state, m.StateReport)
        assert state.faults & Fault.SATURATED


async def test_joint_angles_outside_limits_are_rejected() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        reply = await host.request(m.SetJointAngles((0.5, 1.3, 0.5)), T00)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.JOINT_LIMIT
        assert reply.body.detail == 2
        reply = await host.request(m.SetJointAngles((0.5, 0.6, 0.7)), T00)
        assert isinstance(reply.body, m.Ack)
        await _settle(va.agent(0, 0))
        measured = va.agent(0, 0).state.measured
        assert np.all(
            np.abs(measured - np.array(m.SetJointAngles((0.5, 0.6, 0.7)).theta)) <= 2 * ENCODER_LSB
        )


@pytest.mark.parametrize("faulty", [False, True])
async def test_duplicate_seq_is_executed_once_and_acked_again(faulty: bool) -> None:
    cfg = VirtualArrayConfig(all_faults=AgentFaults(execute_duplicates=faulty))
    async with VirtualArray(1, 1, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        before = agent.state.counters.executed
        first = await host.request(m.SetPose(0.0, 0.1, 95.0), T00, seq=4242)
        again = await host.request(
            m.SetPose(0.0, 0.1, 95.0), T00, seq=4242, flags=Flags.ACK_REQUESTED | Flags.RETRANSMIT
        )
        assert first.body == again.body
        assert agent.state.counters.executed - before == (2 if faulty else 1)
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        # The report counts what ran before it; GetState itself is counted after.
        assert state.executed + 1 == agent.state.counters.executed


async def test_other_request_reusing_a_seq_is_executed_not_answered_from_the_cache() -> None:
    # A new host session may reuse a (src, seq) still inside the dedup window.
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        before = agent.state.counters.executed
        first = await host.request(m.SetPose(0.0, 0.1, 95.0), T00, seq=777)
        assert not isinstance(first.body, (m.StateReport, m.Nack))
        state = await host.request(m.GetState(), T00, seq=777)
        assert isinstance(state.body, m.StateReport)
        assert state.body.executed == before + 1
        assert agent.state.counters.executed - before == 2
        assert agent.counters.duplicates == 0
        # Same type, different body: also a new request.
        pong = await host.request(m.Ping(1), T00, seq=778)
        assert isinstance(pong.body, m.Pong)
        assert pong.body.nonce == 1
        pong = await host.request(m.Ping(2), T00, seq=778)
        assert isinstance(pong.body, m.Pong)
        assert pong.body.nonce == 2
        # The replacing request is itself de-duplicated: its retransmission is answered
        # with its own reply, and runs once.
        ran = agent.state.counters.executed
        again = await host.request(
            m.Ping(2), T00, seq=778, flags=Flags.ACK_REQUESTED | Flags.RETRANSMIT
        )
        assert again.body == pong.body
        assert agent.state.counters.executed == ran
        assert agent.counters.duplicates == 1


@pytest.mark.parametrize("never_latch", [False, True])
async def test_heartbeat_loss_puts_the_tile_in_latched_safe_hold(never_latch: bool) -> None:
    cfg = VirtualArrayConfig(all_faults=AgentFaults(never_latch_heartbeat=never_latch))
    async with VirtualArray(1, 1, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        await asyncio.sleep(2.0)  # unarmed watchdog: silence is fine
        assert agent.mode is TileMode.IDLE
        assert not agent.watchdog.latched
        await host.send(m.Heartbeat(), fp.BROADCAST)
        await host.request(m.SetPose(0.0, 0.0, 60.0), T00)
        await asyncio.sleep(0.3)
        assert agent.state.setpoint.moving  # type: ignore[union-attr]
        await asyncio.sleep(0.3)  # > 0.5 s since the heartbeat: trips mid-move
        assert agent.watchdog.latched
        assert agent.mode is TileMode.SAFE_HOLD
        held = agent.state.generator.target.copy()  # type: ignore[union-attr]
        measured_at_trip = agent.state.measured.copy()
        assert np.all(np.abs(held - measured_at_trip) < 0.05)
        # Heartbeats alone do not clear the latch; motion is refused.
        await host.send(m.Heartbeat(), fp.BROADCAST)
        reply = await host.request(m.SetPose(*NEUTRAL_POSE), T00)
        if never_latch:
            assert isinstance(reply.body, m.PoseTaken)  # the fault the conformance suite catches
            return
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.LATCHED
        await asyncio.sleep(1.0)
        moved = np.abs(agent.state.measured - held).max()
        assert moved < 3 * ENCODER_LSB
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        assert state.mode is TileMode.SAFE_HOLD
        assert state.faults & Fault.WATCHDOG_LATCHED
        assert isinstance((await host.request(m.Resume(), T00)).body, m.Ack)
        reply = await host.request(m.SetPose(*NEUTRAL_POSE), T00)
        assert isinstance(reply.body, m.PoseTaken)


async def test_emergency_stop_decelerates_within_acc_max_and_latches() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        period = 1 / 250
        trace: list[tuple[float, np.ndarray, np.ndarray]] = []
        original = agent._tick

        def recording_tick(now: float) -> None:
            original(now)
            sp = agent.state.setpoint
            assert sp is not None
            trace.append((now, sp.theta.copy(), sp.velocity_ff.copy()))

        agent._tick = recording_tick  # type: ignore[method-assign]
        await host.request(m.SetPose(0.0, 0.0, 20.0), T00)
        await asyncio.sleep(0.4)
        assert np.abs(agent.state.setpoint.velocity_ff).max() > 1.0  # type: ignore[union-attr]
        assert isinstance((await host.request(m.EmergencyStop(), T00)).body, m.Ack)
        await asyncio.sleep(3.0)
        acc = agent.state.tile.acc_max
        for (_, _, v0), (_, _, v1) in itertools.pairwise(trace):
            assert np.abs(v1 - v0).max() <= acc * period + 1e-9
        assert not agent.state.setpoint.moving
        assert agent.mode is TileMode.ESTOP
        reply = await host.request(m.SetPose(*NEUTRAL_POSE), T00)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.LATCHED
        assert isinstance((await host.request(m.Resume(), T00)).body, m.Ack)
        reply = await host.request(m.SetPose(*NEUTRAL_POSE), T00)
        assert isinstance(reply.body, m.PoseTaken)


async def test_close_leaves_motors_energised_holding_measured_angles() -> None:
    va = VirtualArray(1, 1)
    async with va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        await host.request(m.SetPose(0.0, 0.0, 30.0), T00)
        await asyncio.sleep(0.3)
    loop_now = asyncio.get_running_loop().time()
    driver = va.drivers[(0, 0)]
    assert driver.energised
    held = driver.read_angles(loop_now)
    await asyncio.sleep(2.0)
    later = driver.read_angles(asyncio.get_running_loop().time())
    assert np.abs(later - held).max() < 0.02


async def test_state_right_after_arrival_reports_the_arrived_pose() -> None:
    """Regression: the measured pose must not be a stale FK result from before the move."""
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        agent = va.agent(0, 0)
        loop = asyncio.get_running_loop()
        # Start a short move just after a housekeeping pass, so none runs during it.
        await asyncio.sleep(agent.state.next_housekeeping - loop.time() + 0.01)
        await host.request(m.SetPose(0.0, 0.0, 93.0), T00)
        arrival = agent.state.generator.arrival_time()  # type: ignore[union-attr]
        await asyncio.sleep(arrival - loop.time() + 0.1)  # + the motor settling
        assert loop.time() < agent.state.next_housekeeping
        state = (await host.request(m.GetState(), T00)).body
        assert isinstance(state, m.StateReport)
        assert math.isclose(state.r, 93.0, abs_tol=0.3)


async def test_cancelling_run_mid_move_leaves_the_motors_holding() -> None:
    start = joint_angles_from_pose(*NEUTRAL_POSE).theta
    driver = SimMotorDriver(SimMotors(3, start_angles=start))
    agent = TileAgent({}, driver)
    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(agent.run())
        await asyncio.sleep(0.05)
        target = joint_angles_from_pose(0.0, 0.0, 30.0).theta
        agent.state.generator.move_to(target, 0.05)  # type: ignore[union-attr]
        await asyncio.sleep(0.3)
        assert agent.state.setpoint.moving  # type: ignore[union-attr]
        task.cancel()
    assert task.cancelled()
    now = asyncio.get_running_loop().time()
    held = driver.read_angles(now)
    await asyncio.sleep(2.0)
    assert driver.energised
    assert np.abs(driver.read_angles(asyncio.get_running_loop().time()) - held).max() < 0.02


async def test_heartbeat_loss_puts_every_tile_of_4x4_in_safe_hold() -> None:
    async with VirtualArray(4, 4) as va, Host(va.host) as host:
        await enumerate_array(host, 4, 4)
        for _ in range(5):
            await host.send(m.Heartbeat(), fp.BROADCAST)
            await asyncio.sleep(0.1)
        assert all(a.watchdog.armed and not a.watchdog.latched for _, a in va.tiles())
        await asyncio.sleep(0.6)  # > HEARTBEAT_TIMEOUT of silence
        assert all(a.watchdog.latched for _, a in va.tiles())
        assert all(a.mode is TileMode.SAFE_HOLD for _, a in va.tiles())
        # Broadcast Resume clears every latch; the tiles stay holding.
        await host.send(m.Resume(), fp.BROADCAST)
        await asyncio.sleep(0.05)
        assert not any(a.watchdog.latched for _, a in va.tiles())
        assert all(a.mode is TileMode.SAFE_HOLD for _, a in va.tiles())
