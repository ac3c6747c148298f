"""Stage + commit (simultaneous start), strain nack, vibrate, config and calibration."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey, NackCode, TileMode
from firmware_proto.timing import min_commit_delay_us
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry
from tilenet.workspace.material import pair_violation

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]


async def test_commit_starts_every_tile_of_8x8_within_one_setpoint_period() -> None:
    rows = cols = 8
    async with VirtualArray(rows, cols) as va, Host(va.host) as host:
        await enumerate_array(host, rows, cols, settle=0.5)
        for r in range(rows):
            for c in range(cols):
                reply = await host.request(
                    m.StagePose(0.0, 0.0, 70.0 + r + c, batch=7), fp.tile_address(r, c)
                )
                assert isinstance(reply.body, m.PoseTaken)
        assert all(not a.state.setpoint.moving for _, a in va.tiles())  # type: ignore[union-attr]
        commit = fp.Message(m.Commit(7, 0), seq=1, src=fp.HOST, dst=fp.BROADCAST)
        frame_bytes = len(fp.encode(commit))
        delay = int(min_commit_delay_us(rows + cols - 2, frame_bytes)) + 2000
        t_sent = asyncio.get_running_loop().time()
        await host.send(m.Commit(7, delay), fp.BROADCAST)
        await asyncio.sleep(0.2)
        starts = [a.state.last_commit_start for _, a in va.tiles()]
        ticks = [a.state.last_commit_tick for _, a in va.tiles()]
        assert all(s is not None for s in starts)
        assert all(t is not None for t in ticks)
        period = 1 / 250
        start_spread = max(starts) - min(starts)  # type: ignore[type-var,operator]
        tick_spread = max(ticks) - min(ticks)  # type: ignore[type-var,operator]
        rx = [a.state.last_commit_rx for _, a in va.tiles()]
        rx_spread = max(rx) - min(rx)  # type: ignore[type-var,operator]
        # The Commit reached the far corner 14 store-and-forward hops (~3.2 ms) after the
        # root; the hop compensation brings the starts within a quarter period.
        assert rx_spread > period / 2, rx_spread
        assert start_spread < period / 4, start_spread
        assert tick_spread <= period + 1e-9, tick_spread
        assert min(starts) >= t_sent + delay * 1e-6 - 1e-3  # type: ignore[type-var,operator]
        assert all(a.state.setpoint.moving for _, a in va.tiles())  # type: ignore[union-attr]


async def test_commit_of_another_batch_does_not_start_and_unicast_is_nacked() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        me = fp.tile_address(0, 0)
        await host.request(m.StagePose(0.0, 0.0, 60.0, batch=3), me)
        reply = await host.request(m.Commit(4, 0), me)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.NO_STAGED_MOVE
        await asyncio.sleep(0.1)
        assert not va.agent(0, 0).state.setpoint.moving  # type: ignore[union-attr]
        reply = await host.request(m.Commit(3, 0), me)
        assert isinstance(reply.body, m.Ack)
        await asyncio.sleep(0.1)
        assert va.agent(0, 0).state.setpoint.moving  # type: ignore[union-attr]


async def test_move_straining_the_material_is_nacked() -> None:
    # An explicit margin (not the default), so the poses below keep their meaning.
    geom = ArrayGeometry(rows=1, cols=2, strain_margin=0.3)
    async with VirtualArray(1, 2, VirtualArrayConfig(array=geom)) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        west, east = fp.tile_address(0, 0), fp.tile_address(0, 1)
        away_w = m.SetPose(-math.pi, 0.40, 90.0)  # tilt west, away from the neighbour
        away_e = m.SetPose(0.0, 0.27, 90.0)  # tilt east, away
        w_pose = (away_w.delta, away_w.phi, away_w.r)
        e_pose = (away_e.delta, away_e.phi, away_e.r)
        assert pair_violation(w_pose, NEUTRAL_POSE, (0, 1), geom) is None
        assert pair_violation(w_pose, e_pose, (0, 1), geom) is not None
        assert isinstance((await host.request(away_w, west)).body, m.PoseTaken)
        await asyncio.sleep(0.05)  # the NeighbourPose announcement crosses the link
        reply = await host.request(away_e, east)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.STRAIN_LIMIT
        assert reply.body.detail == int(fp.Port.W)
        assert not va.agent(0, 1).state.setpoint.moving  # type: ignore[union-attr]
        # A milder tilt is fine, and a wider margin (set over the wire) admits the first.
        assert isinstance((await host.request(m.SetPose(0.0, 0.05, 90.0), east)).body, m.PoseTaken)
        reply = await host.request(m.SetConfig(ConfigKey.STRAIN_MARGIN, 0.6), east)
        assert isinstance(reply.body, m.ConfigValue)
        assert isinstance((await host.request(away_e, east)).body, m.PoseTaken)


async def test_vibrate_oscillates_r_and_amplitude_zero_stops() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        me = fp.tile_address(0, 0)
        agent = va.agent(0, 0)
        assert isinstance((await host.request(m.Vibrate(10.0, 10.0), me)).body, m.Ack)
        await asyncio.sleep(0.3)
        assert agent.mode is TileMode.VIBRATING
        thetas = []
        for _ in range(25):
            await asyncio.sleep(0.004)
            thetas.append(agent.state.setpoint.theta.copy())  # type: ignore[union-attr]
        spread = np.ptp(np.array(thetas), axis=0)
        assert spread.min() > 0.05
        assert isinstance((await host.request(m.Vibrate(0.0, 10.0), me)).body, m.Ack)
        await asyncio.sleep(1.0)
        assert agent.mode is TileMode.IDLE


async def test_config_get_set_and_bad_value() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        me = fp.tile_address(0, 0)
        got = (await host.request(m.GetConfig(ConfigKey.SETPOINT_RATE), me)).body
        assert isinstance(got, m.ConfigValue)
        assert got.value == 250.0
        reply = await host.request(m.SetConfig(ConfigKey.HEARTBEAT_TIMEOUT, 100.0), me)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.BAD_VALUE
        assert reply.body.detail == int(ConfigKey.HEARTBEAT_TIMEOUT)
        reply = await host.request(m.SetConfig(ConfigKey.SETPOINT_RATE, 500.0), me)
        assert isinstance(reply.body, m.ConfigValue)
        assert reply.body.value == 500.0
        ticks = va.agent(0, 0).counters.ticks
        await asyncio.sleep(1.0)
        assert abs(va.agent(0, 0).counters.ticks - ticks - 500) <= 1
        # Persisted in the tile's store.
        assert va.stores[(0, 0)].load("config")["SETPOINT_RATE"] == 500.0  # type: ignore[index]


async def test_calibration_is_persisted_across_a_restart() -> None:
    async with VirtualArray(1, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        east = fp.tile_address(0, 1)
        zero, rev = (10, 20, 30), (False, True, False)
        assert isinstance((await host.request(m.SetCalibration(zero, rev), east)).body, m.Ack)
        va.kill((0, 1))
        await asyncio.sleep(0.5)
        va.restart((0, 1))
        await asyncio.sleep(0.5)
        cal = (await host.request(m.GetCalibration(), east)).body
        assert isinstance(cal, m.Calibration)
        assert cal.zero == zero
        assert cal.reversed == rev
        assert cal.persisted


async def test_stop_discards_a_staged_move() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        me = fp.tile_address(0, 0)
        await host.request(m.StagePose(0.0, 0.0, 60.0, batch=2), me)
        assert isinstance((await host.request(m.Stop(), me)).body, m.Ack)
        reply = await host.request(m.Commit(2, 0), me)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.NO_STAGED_MOVE


async def test_pose_commands_need_enumeration_joint_commands_do_not() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await asyncio.sleep(0.05)
        reply = await host.request(m.SetPose(*NEUTRAL_POSE), fp.LOCAL)
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.NOT_ENUMERATED
        reply = await host.request(m.SetJointAngles((0.6, 0.6, 0.6)), fp.LOCAL)
        assert isinstance(reply.body, m.Ack)
        assert va.agent(0, 0).state.setpoint is not None
