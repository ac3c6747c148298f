"""Quiescent tiles (issue 14): a tile with nothing to do does not tick, and nothing else changes.

One scripted scenario on a 3×3 virtual array — enumeration, moves, a vibration,
a state stream, stage/commit with a delayed start, a heartbeat watchdog trip
and resume, a cut and restored cable, a load pushing one tile's legs while it
sleeps — is run with quiescence on and off. Everything observable must be the
same, bit for bit: every frame the host receives (bytes and arrival time), the
legs' true angles and speeds sampled every 10 ms, every tile's final state;
and the setpoint logs must differ only by repeats of an unchanged setpoint.
The quiescent run must also have skipped most ticks (else the test proves
nothing).
"""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest
from agent_harness import Host, enumerate_array
from numpy.typing import NDArray

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent.ticker import SharedTicker

ROWS = COLS = 3
PUSHED = (2, 2)


def _snapshot(va: VirtualArray) -> dict[Any, Any]:
    """Each tile's state that a quiescent tile must keep exactly (not counters.ticks)."""
    out: dict[Any, Any] = {}
    for rc, a in va.tiles():
        st = a.state
        sp = st.setpoint
        assert sp is not None
        counters = {k: v for k, v in vars_of(st.counters).items() if k != "ticks"}
        out[rc] = (
            st.measured.tobytes(),
            sp.theta.tobytes(),
            sp.velocity_ff.tobytes(),
            st.mode,
            st.target_pose,
            st.current_pose,
            st.links_up,
            st.seq,
            st.next_housekeeping,
            st.next_link_state,
            st.watchdog.latched,
            st.watchdog.trips,
            st.last_commit_tick,
            tuple(sorted(counters.items())),
            tuple((p, ps.rx_frames, ps.tx_frames, ps.last_rx) for p, ps in st.ports.items()),
        )
    return out


def vars_of(obj: Any) -> dict[str, Any]:
    return {name: getattr(obj, name) for name in obj.__slots__}


def _push(now: float, q: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """A load on the pushed tile's first leg between 2.6 and 2.7 s (N·m)."""
    tau = np.zeros_like(q)
    if 2.6 <= now < 2.7:
        tau[3 * (PUSHED[0] * COLS + PUSHED[1])] = 0.05
    return tau


async def _script(va: VirtualArray, host: Host) -> None:
    await enumerate_array(host, ROWS, COLS)
    await asyncio.sleep(0.6)
    t11, t01 = fp.tile_address(1, 1), fp.tile_address(0, 1)
    assert isinstance((await host.request(m.SetPose(0.5, 0.15, 80.0), t11)).body, m.PoseTaken)
    await host.request(m.StreamState(5.0), fp.tile_address(1, 0))
    await asyncio.sleep(0.7)
    await host.request(m.Vibrate(3.0, 6.0), t01)
    await asyncio.sleep(0.3)
    await host.request(m.Vibrate(0.0, 6.0), t01)
    for rc in ((0, 2), (2, 0)):
        await host.request(m.StagePose(0.2, 0.1, 90.0, batch=7), fp.tile_address(*rc))
    await host.send(m.Commit(7, 150_000), BROADCAST)
    await asyncio.sleep(0.5)
    va.motors.external_torque = _push  # the pushed tile is asleep when the load comes
    await host.send(m.Heartbeat(), BROADCAST)
    await asyncio.sleep(1.2)  # no more heartbeats: every watchdog trips
    await host.request(m.GetState(), fp.tile_address(2, 2))
    await host.send(m.Resume(), BROADCAST)
    va.cut((1, 1), (1, 2))
    await asyncio.sleep(2.5)  # long enough for both ends to declare the link down
    va.restore((1, 1), (1, 2))
    await asyncio.sleep(1.0)
    await host.request(m.GetState(), fp.tile_address(1, 1))
    await host.request(m.StreamState(0.0), fp.tile_address(1, 0))
    await asyncio.sleep(0.8)


def _run(quiescent: bool) -> dict[str, Any]:
    async def main() -> dict[str, Any]:
        cfg = VirtualArrayConfig(quiescent=quiescent, record_setpoints=True)
        va = VirtualArray(ROWS, COLS, cfg)
        frames: list[tuple[float, bytes]] = []
        trace: list[bytes] = []
        loop = asyncio.get_running_loop()
        original = va.host.receive

        async def receive() -> bytes:
            chunk = await original()
            frames.append((loop.time(), chunk))
            return chunk

        va.host.receive = receive  # type: ignore[method-assign]

        pushed: list[Any] = [None, 0, None]

        async def sample() -> None:
            pushed_agent = va.agent(*PUSHED)
            while True:
                await asyncio.sleep(0.01)
                now = loop.time()
                va.motors.advance(now)
                trace.append(va.motors.q.tobytes() + va.motors.w.tobytes())
                if va.ticker is not None and 2.58 < now < 2.6:
                    pushed[0] = va.ticker.is_asleep(id(pushed_agent))
                    pushed[1] = pushed_agent.counters.ticks
                elif now >= 2.7 and pushed[2] is None:
                    pushed[2] = pushed_agent.counters.ticks

        async with va, Host(va.host) as host, asyncio.TaskGroup() as tg:
            sampler = tg.create_task(sample())
            await _script(va, host)
            sampler.cancel()
            snapshot = _snapshot(va)
            ticks = sum(a.counters.ticks for _, a in va.tiles())
            ticker = va.ticker
            assert isinstance(ticker, SharedTicker)
        return {
            "frames": frames,
            "trace": trace,
            "state": snapshot,
            "logs": va.setpoint_log,
            "ticks": ticks,
            "calls": ticker.calls,
            "pushed": pushed,
        }

    return run_virtual(main)


def _without_repeats(log: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
    out: list[tuple[float, ...]] = []
    for rec in log:
        if not out or out[-1] != rec[1:]:
            out.append(rec[1:])
    return out


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any]]:
    return _run(True), _run(False)


def test_quiescent_run_is_the_ticking_run_bit_for_bit(
    runs: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    quiet, ticking = runs
    assert len(ticking["frames"]) > 50
    assert quiet["frames"] == ticking["frames"]
    assert len(ticking["trace"]) > 700
    assert quiet["trace"] == ticking["trace"]
    assert quiet["state"] == ticking["state"]
    for rc, log in ticking["logs"].items():
        assert _without_repeats(quiet["logs"][rc]) == _without_repeats(log), rc


def test_the_scenario_exercises_what_it_claims(
    runs: tuple[dict[str, Any], dict[str, Any]],
) -> None:
    quiet, ticking = runs
    # Most ticks were skipped, and the pushed tile was woken by its encoders.
    assert quiet["ticks"] < ticking["ticks"] / 3
    state = ticking["state"]
    assert all(s[10] is False for s in state.values())  # resumed after the trip
    assert all(s[11] == 1 for s in state.values())  # every watchdog tripped once
    trace = np.frombuffer(b"".join(ticking["trace"]), dtype=np.float64).reshape(
        len(ticking["trace"]), 2, -1
    )
    leg = 3 * (PUSHED[0] * COLS + PUSHED[1])
    assert np.ptp(trace[:, 0, leg]) > 1e-3  # the load moved the pushed leg
    times = [t for t, _ in ticking["frames"]]
    assert max(times) - min(times) > 6.0
    # The pushed tile slept until the load came, then its encoders woke it.
    assert quiet["pushed"][0] is True
    assert quiet["pushed"][2] - quiet["pushed"][1] > 10
