"""Property: whatever commands arrive, no setpoint outside the θ limits in force is emitted."""

from __future__ import annotations

import asyncio
import math

import looptime
import numpy as np
from agent_harness import Host, enumerate_array
from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey
from firmware_proto.examples import examples
from firmware_proto.header import Flags
from sim.motors import SimMotorDriver, SimMotors
from sim.virtual_array import VirtualArray
from tilenet.agent import TileAgent
from tilenet.aliases import NEUTRAL_POSE
from tilenet.kinematics import joint_angles_from_pose

_pose = st.tuples(
    st.floats(-math.pi, math.pi), st.floats(0.0, math.pi / 2), st.floats(0.0, 200.0), st.booleans()
)
_command = st.one_of(
    _pose.map(lambda p: m.SetPose(*p)),
    _pose.map(lambda p: m.StagePose(*p, batch=1)),
    st.just(m.Commit(1, 0)),
    st.tuples(*[st.floats(-0.5, 1.6)] * 3).map(m.SetJointAngles),
    st.tuples(st.floats(0.0, 100.0), st.floats(0.0, 100.0)).map(lambda a: m.Vibrate(*a)),
    st.sampled_from([m.Hold(), m.Stop(), m.EmergencyStop(), m.Resume(), m.Heartbeat()]),
    st.tuples(st.sampled_from([ConfigKey.THETA_MIN, ConfigKey.THETA_MAX]), st.floats(0.0, 1.3)).map(
        lambda kv: m.SetConfig(*kv)
    ),
    st.tuples(st.sampled_from([ConfigKey.VEL_MAX, ConfigKey.ACC_MAX]), st.floats(0.01, 50.0)).map(
        lambda kv: m.SetConfig(*kv)
    ),
)
_stream = st.lists(st.tuples(st.floats(0.0, 0.4), _command), min_size=1, max_size=12)


class _LimitCheckingDriver(SimMotorDriver):
    """Records every commanded θ with the limits in force when it was emitted."""

    agent: TileAgent | None = None
    violations: list[tuple[float, list[float], float, float]]

    def command(self, theta: np.ndarray, velocity_ff: np.ndarray, now: float) -> None:
        agent = self.agent
        assert agent is not None
        lo, hi = agent.state.tile.theta_min, agent.state.tile.theta_max
        if not (
            np.all(np.isfinite(theta)) and theta.min() >= lo - 1e-9 and theta.max() <= hi + 1e-9
        ):
            self.violations.append((now, theta.tolist(), lo, hi))
        super().command(theta, velocity_ff, now)


async def _run(stream: list[tuple[float, m.Body]]) -> list[tuple[float, list[float], float, float]]:
    start = joint_angles_from_pose(*NEUTRAL_POSE).theta
    driver = _LimitCheckingDriver(SimMotors(3, start_angles=start))
    driver.violations = []
    agent = TileAgent({}, driver)
    driver.agent = agent
    async with asyncio.TaskGroup() as tg:
        tg.create_task(agent.run())
        await asyncio.sleep(0.01)
        usb = agent.state.ports[fp.Port.USB]
        for seq, (delay, body) in enumerate(stream, start=1):
            await asyncio.sleep(delay)
            msg = fp.Message(body, seq=seq, src=fp.HOST, dst=fp.LOCAL, flags=Flags.ACK_REQUESTED)
            agent._on_message(usb, msg, asyncio.get_running_loop().time())
        await asyncio.sleep(1.0)  # let the last command's motion play out
        agent.close()
    assert agent.counters.handler_errors == 0
    return driver.violations


@settings(max_examples=25)
@given(_stream)
def test_no_setpoint_outside_the_limits_in_force(stream: list[tuple[float, m.Body]]) -> None:
    loop = looptime.new_event_loop(start=0)
    try:
        violations = loop.run_until_complete(_run(stream))
    finally:
        loop.close()
    assert violations == []


_ADDRESSES = st.sampled_from(
    [fp.LOCAL, fp.BROADCAST, fp.HOST, fp.UNASSIGNED, 0x0000, 0x0001, 0x0100, 0x0101, 0x0505]
)
_frames = st.lists(
    st.tuples(
        st.sampled_from(list(examples())),
        st.integers(0, 0xFFFF),  # seq
        _ADDRESSES,  # src
        _ADDRESSES,  # dst
        st.integers(0, 7),  # flags
        st.integers(0, 255),  # hops
        st.integers(0, 255),  # hop_limit
        st.sampled_from(list(fp.Port)),  # arrival port
        st.floats(0.0, 0.05),  # delay before it
    ),
    min_size=1,
    max_size=30,
)


async def _bombard(frames: list[tuple[object, ...]]) -> tuple[TileAgent, list[object]]:
    va = VirtualArray(2, 2)
    async with va, Host(va.host) as host:
        await enumerate_array(host, 2, 2)
        agent = va.agent(0, 0)
        for example, seq, src, dst, flags, hops, hop_limit, port, delay in frames:
            assert isinstance(example, fp.Message)
            await asyncio.sleep(delay)  # type: ignore[arg-type]
            msg = fp.Message(
                example.body,
                seq=seq,  # type: ignore[arg-type]
                src=src,  # type: ignore[arg-type]
                dst=dst,  # type: ignore[arg-type]
                flags=flags,  # type: ignore[arg-type]
                hops=hops,  # type: ignore[arg-type]
                hop_limit=hop_limit,  # type: ignore[arg-type]
            )
            agent._on_message(agent.state.ports[port], msg, asyncio.get_running_loop().time())  # type: ignore[index]
        await asyncio.sleep(0.5)
        errors = [a.counters.handler_errors for _, a in va.tiles()]
        limits = []
        for _, a in va.tiles():
            theta = a.state.setpoint.theta  # type: ignore[union-attr]
            limits.append(bool(theta.min() >= a.state.tile.theta_min - 1e-9))
            limits.append(bool(theta.max() <= a.state.tile.theta_max + 1e-9))
        return agent, [errors, limits]


@settings(max_examples=20)
@given(_frames)
def test_any_catalogue_message_with_any_header_never_breaks_a_tile(
    frames: list[tuple[object, ...]],
) -> None:
    loop = looptime.new_event_loop(start=0)
    try:
        _, (errors, limits) = loop.run_until_complete(_bombard(frames))
    finally:
        loop.close()
    assert errors == [0, 0, 0, 0]
    assert all(limits)
