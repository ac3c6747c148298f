"""Unit tests of the agent's sans-I/O parts: watchdog, stream pacer, stores, config, ports."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.budget import max_stream_rate_hz
from firmware_proto.enums import ConfigKey, NackCode, TileMode
from sim.motors import SimMotorDriver, SimMotors
from sim.virtual_array import VirtualArray
from tilenet.agent import (
    NO_FAULTS,
    AgentConfig,
    AgentFaults,
    JsonFileStore,
    MemoryStore,
    StoreError,
    TileAgent,
)
from tilenet.agent.config import initial_variables
from tilenet.agent.ports import PortState
from tilenet.agent.receive import deliver
from tilenet.agent.setpoint_loop import watchdog_trip
from tilenet.agent.streaming import StreamPacer, stream_rate_cap
from tilenet.agent.table import HANDLERS
from tilenet.agent.watchdog import HeartbeatWatchdog
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import joint_angles_from_pose


def test_watchdog_is_armed_by_the_first_heartbeat_and_latches() -> None:
    wd = HeartbeatWatchdog(0.5)
    assert not wd.check(100.0)  # never armed: never trips
    wd.feed(1.0)
    assert not wd.check(1.49)
    assert wd.check(1.5)
    assert wd.latched
    assert wd.trips == 1
    assert not wd.check(2.0)  # trips once
    wd.feed(2.1)  # heartbeats do not clear the latch
    assert wd.latched
    wd.resume()
    assert not wd.latched
    assert not wd.armed
    assert not wd.check(10.0)


class _SilentLink(fp.link.Link):  # type: ignore[misc]
    """A Link nothing is read from or written to: frames stay in the port's queue."""

    url = "silent://"

    async def send(self, frame: bytes) -> None: ...
    async def receive(self) -> bytes:
        return b""

    async def close(self) -> None: ...
    @property
    def is_open(self) -> bool:
        return True


def _booted_agent(faults: AgentFaults = NO_FAULTS) -> TileAgent:
    """A tile with a USB port only, booted at t = 0 without an event loop (the core only)."""
    start = joint_angles_from_pose(*NEUTRAL_POSE).theta
    driver = SimMotorDriver(SimMotors(3, start_angles=start))
    agent = TileAgent({fp.Port.USB: _SilentLink()}, driver, faults=faults)
    agent.boot(0.0)
    return agent


def _queued(ps: PortState) -> list[fp.Message]:
    return [x for x in fp.Decoder().feed(b"".join(ps.tx_queue)) if isinstance(x, fp.Message)]


def _heartbeat(seq: int) -> fp.Message:
    return fp.Message(m.Heartbeat(), seq=seq, src=fp.HOST, dst=fp.BROADCAST)


@pytest.mark.parametrize("faulty", [False, True])
def test_heartbeat_handler_keeps_the_latch_unless_the_fault_wraps_it(faulty: bool) -> None:
    # One handler called straight from the table: no event loop, no links.
    agent = _booted_agent(AgentFaults(never_latch_heartbeat=faulty))
    ctx, st = agent.ctx, agent.state
    usb = st.ports[fp.Port.USB]
    heartbeat = ctx.handlers[m.Heartbeat]
    assert (heartbeat is HANDLERS[m.Heartbeat]) is not faulty
    assert heartbeat(ctx, _heartbeat(1), usb, 0.0) is None
    assert st.watchdog.armed
    assert st.watchdog.check(0.6)  # no heartbeat for longer than the 0.5 s timeout
    watchdog_trip(ctx, 0.6)
    assert st.mode is TileMode.SAFE_HOLD
    heartbeat(ctx, _heartbeat(2), usb, 0.7)
    # The conforming tile stays latched until Resume; the faulty one forgot to latch.
    assert st.watchdog.latched is not faulty
    assert (st.mode is TileMode.SAFE_HOLD) is not faulty
    assert st.latched is not faulty


def test_a_motion_request_while_latched_is_nacked_without_moving() -> None:
    agent = _booted_agent()
    st = agent.state
    usb = st.ports[fp.Port.USB]
    st.watchdog.feed(0.0)
    assert st.watchdog.check(1.0)
    target = st.generator.target.copy()  # type: ignore[union-attr]
    msg = fp.Message(
        m.SetJointAngles((0.2, 0.2, 0.2)),
        seq=7,
        src=fp.HOST,
        dst=fp.LOCAL,
        flags=fp.Flags.ACK_REQUESTED,
    )
    deliver(agent.ctx, msg, usb, 1.0)
    assert st.counters.refused == 1
    assert st.counters.executed == 0
    assert np.array_equal(st.generator.target, target)  # type: ignore[union-attr]
    (reply,) = _queued(usb)
    assert reply.seq == 7
    assert reply.dst == fp.HOST
    assert reply.flags & fp.Flags.RESPONSE
    assert reply.body == m.Nack(m.SetJointAngles.TYPE, NackCode.LATCHED, 0, 0)


@pytest.mark.parametrize(
    ("body", "flags", "answer"),
    [
        (m.Ping(5), fp.Flags.NONE, m.Pong(5, 0)),  # a query is answered without the flag
        (m.Ping(5), fp.Flags.ACK_REQUESTED, m.Pong(5, 0)),
        (m.Hold(), fp.Flags.NONE, None),  # a command without the flag: silence
        (m.Hold(), fp.Flags.ACK_REQUESTED, m.Ack(m.Hold.TYPE, 0)),
        (m.SetJointAngles((0.3, 0.3, 0.3)), fp.Flags.NONE, None),
        (m.Commit(99, 0), fp.Flags.NONE, m.Nack(m.Commit.TYPE, NackCode.NO_STAGED_MOVE, 0, 99)),
        # A refusal is always answered (not enumerated: the yaw is unknown).
        (
            m.SetPose(*NEUTRAL_POSE),
            fp.Flags.NONE,
            m.Nack(m.SetPose.TYPE, NackCode.NOT_ENUMERATED, 0, 0),
        ),
        (
            m.GetConfig(ConfigKey.STREAM_RATE),
            fp.Flags.NONE,
            m.ConfigValue(ConfigKey.STREAM_RATE, 0),
        ),
        (m.SetConfig(ConfigKey.VEL_MAX, 2.0), fp.Flags.NONE, None),  # not a query: silence
        (
            m.SetConfig(ConfigKey.VEL_MAX, 2.0),
            fp.Flags.ACK_REQUESTED,
            m.ConfigValue(ConfigKey.VEL_MAX, 2.0),
        ),
        # Link-local chatter is never answered, whatever its flags.
        (m.NeighbourPose(*NEUTRAL_POSE, *NEUTRAL_POSE), fp.Flags.ACK_REQUESTED, None),
    ],
)
def test_the_answer_follows_the_flag_rule(
    body: m.Body, flags: fp.Flags, answer: m.Body | None
) -> None:
    agent = _booted_agent()
    usb = agent.state.ports[fp.Port.USB]
    deliver(agent.ctx, fp.Message(body, seq=3, src=fp.HOST, dst=fp.LOCAL, flags=flags), usb, 0.0)
    assert [r.body for r in _queued(usb)] == ([] if answer is None else [answer])
    usb.tx_queue.clear()
    # The same request broadcast is executed (or refused) but never answered.
    broadcast = fp.Message(body, seq=4, src=fp.HOST, dst=fp.BROADCAST, flags=flags)
    deliver(agent.ctx, broadcast, usb, 0.0)
    assert _queued(usb) == []


def test_watchdog_rejects_a_non_positive_timeout() -> None:
    with pytest.raises(ValueError, match="timeout"):
        HeartbeatWatchdog(0.0)


def test_stream_pacer_keeps_absolute_deadlines_and_respects_the_cap() -> None:
    pacer = StreamPacer()
    assert pacer.start(1000.0, 50.0, 0.0) == 50.0
    sent = [t / 1000 for t in range(0, 2000) if pacer.due(t / 1000)]
    assert len(sent) == 100  # 2 s at 50 Hz, no drift from the 1 ms polling
    assert sent[:3] == [0.0, 0.02, 0.04]
    # Far behind: skip, no burst.
    pacer.start(10.0, 100.0, 0.0)
    assert pacer.due(0.0)
    assert pacer.due(5.0)
    assert not pacer.due(5.05)
    assert pacer.start(0.0, 100.0, 6.0) == 0.0
    assert not pacer.active


def test_stream_cap_is_the_link_budget_shared_by_the_array() -> None:
    assert stream_rate_cap(64, 1e6, 0.5) == pytest.approx(max_stream_rate_hz(64, 1e6, 0.5))
    assert stream_rate_cap(1024, 1e6, 0.5) < stream_rate_cap(16, 1e6, 0.5)


def test_memory_store_round_trips_json_and_rejects_the_rest() -> None:
    store = MemoryStore()
    assert store.load("calibration") is None
    store.save("calibration", {"zero_offset": [0.1, 0.2, 0.3], "direction": [1, -1, 1]})
    assert store.load("calibration") == {"zero_offset": [0.1, 0.2, 0.3], "direction": [1, -1, 1]}
    with pytest.raises(StoreError, match="JSON"):
        store.save("config", {"x": object()})


def test_json_file_store_is_atomic_and_reports_corruption(tmp_path: Path) -> None:
    path = tmp_path / "tiles" / "t0_0.json"
    store = JsonFileStore(path)
    assert store.load("config") is None
    store.save("config", {"THETA_MAX": 1.0})
    store.save("calibration", {"zero_offset": [0, 0, 0], "direction": [1, 1, 1]})
    assert json.loads(path.read_text())["config"] == {"THETA_MAX": 1.0}
    assert JsonFileStore(path).load("calibration") == {
        "zero_offset": [0, 0, 0],
        "direction": [1, 1, 1],
    }
    assert [p.name for p in path.parent.iterdir()] == ["t0_0.json"]  # no temporary left
    path.write_text("{not json")
    with pytest.raises(StoreError, match="not valid JSON"):
        store.load("config")


def test_initial_variables_take_geometry_then_valid_stored_values() -> None:
    array = ArrayGeometry(strain_margin=0.4)
    values = initial_variables(
        array,
        AgentConfig(setpoint_rate_hz=500),
        {"THETA_MAX": 1.0, "VEL_MAX": -5.0, "NO_SUCH_KEY": 1.0, "HEARTBEAT_TIMEOUT": "x"},
    )
    assert values[ConfigKey.STRAIN_MARGIN] == 0.4
    assert values[ConfigKey.SETPOINT_RATE] == 500
    assert values[ConfigKey.THETA_MAX] == 1.0
    assert values[ConfigKey.VEL_MAX] == array.tile.vel_max  # out of range: ignored
    assert values[ConfigKey.HEARTBEAT_TIMEOUT] == 0.5


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ("silent_bad_body", "accept_bad_crc"),
        ("silent_route_drops", "forward_to_arrival_port"),
        ("execute_duplicates", "replay_other_requests"),
    ],
)
def test_two_faults_that_replace_the_same_part_are_refused(first: str, second: str) -> None:
    # Each builds its own class for that part: one of the two would be silently dropped.
    with pytest.raises(ValueError, match=f"{first}.*{second}.*got {first}, {second}"):
        AgentFaults(**{first: True, second: True})
    assert AgentFaults(**{first: True, "ignore_hold": True}).any  # other parts combine


def test_agent_config_rejects_a_link_timeout_below_the_exchange_period() -> None:
    with pytest.raises(ValueError, match="link_timeout"):
        AgentConfig(neighbour_period=0.5, link_timeout=0.4)


def test_port_queue_is_bounded_and_counts_drops() -> None:
    ps = PortState(fp.Port.N, _SilentLink(), tx_limit=2)
    assert ps.send(b"a\x00")
    assert ps.send(b"b\x00")
    assert not ps.send(b"c\x00")
    assert ps.tx_dropped == 1
    assert not ps.is_up(0.0, 1.0)  # never heard
    ps.last_rx = 0.0
    assert ps.is_up(0.5, 1.0)
    assert not ps.is_up(1.5, 1.0)
    ps.disabled = True
    assert not ps.is_up(0.5, 1.0)
    assert not ps.send(b"d\x00")


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_state_stream_runs_at_the_granted_rate_and_stops() -> None:
    async with VirtualArray(2, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 2, 2)
        far = fp.tile_address(1, 1)
        assert isinstance((await host.request(m.StreamState(1000.0), far)).body, m.Ack)
        granted = (await host.request(m.GetConfig(ConfigKey.STREAM_RATE), far)).body
        assert isinstance(granted, m.ConfigValue)
        cap = max_stream_rate_hz(4, 1e6, AgentConfig().stream_share)
        assert granted.value == pytest.approx(cap, rel=1e-6)
        host.inbox.clear()
        await asyncio.sleep(1.0)
        reports = [x for x in host.inbox if isinstance(x.body, m.StateReport) and x.src == far]
        assert abs(len(reports) - cap) <= 2
        await host.request(m.StreamState(0.0), far)
        host.inbox.clear()
        await asyncio.sleep(0.5)
        assert not [x for x in host.inbox if isinstance(x.body, m.StateReport)]


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_info_reports_versions_fingerprint_id_and_capabilities() -> None:
    from firmware_proto.enums import Capability

    async with VirtualArray(1, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        info = (await host.request(m.GetInfo(), fp.tile_address(0, 1))).body
        assert isinstance(info, m.Info)
        assert info.protocol_version == fp.PROTOCOL_VERSION
        assert info.schema_fingerprint == fp.SCHEMA_FINGERPRINT
        other = (await host.request(m.GetInfo(), fp.tile_address(0, 0))).body
        assert isinstance(other, m.Info)
        assert info.unique_id
        assert info.unique_id != other.unique_id
        assert info.capability_flags & Capability.LINK_DISABLE
        assert info.capability_flags & Capability.STAGE_COMMIT
