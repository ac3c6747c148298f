"""Setpoint clocks (tilenet.agent.ticker): late-bound ticks, shared vs own timers."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent.ticker import DeadlineTimer, SharedTicker


@pytest.mark.asyncio
@pytest.mark.looptime
@pytest.mark.parametrize("shared", [True, False], ids=["shared", "own"])
async def test_replacing_agent_tick_after_start_takes_effect(shared: bool) -> None:
    """A wrapper put on ``agent._tick`` once the array runs is what the clock calls."""
    # Every period ticks (quiescence off): the tiles here are at rest.
    config = VirtualArrayConfig(shared_ticker=shared, quiescent=False)
    async with VirtualArray(1, 2, config) as va:
        await asyncio.sleep(0.1)
        agent = va.agent(0, 1)
        original = agent._tick
        seen: list[float] = []

        def recording(now: float) -> None:
            original(now)
            seen.append(now)

        agent._tick = recording  # type: ignore[method-assign]
        ticks0 = agent.counters.ticks
        await asyncio.sleep(0.2)
        assert len(seen) == agent.counters.ticks - ticks0 >= 49
        np.testing.assert_allclose(np.diff(seen), 1 / 250, atol=1e-6)


def test_clocks_call_plain_functions_and_survive_a_raising_tick() -> None:
    calls: list[str] = []

    def bad(now: float) -> None:
        calls.append("bad")
        raise RuntimeError("boom")

    async def main() -> tuple[int, int]:
        ticker = SharedTicker(0.01)
        ticker.attach(1, bad)
        ticker.attach(2, lambda now: calls.append("good"))
        timer = DeadlineTimer(0.01, lambda now: calls.append("timer"))
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(ticker.run())
            timer.start()
            await asyncio.sleep(0.055)
            timer.cancel()
            task.cancel()
        return ticker.errors, len(ticker)

    errors, attached = run_virtual(main)
    assert calls.count("good") == calls.count("bad") == errors == 5
    assert calls.count("timer") == 5
    assert attached == 2


def _scenario(shared: bool) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
    async def main() -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
        # Quiescence off: the setpoint logs compared hold every tick of both clocks.
        cfg = VirtualArrayConfig(shared_ticker=shared, record_setpoints=True, quiescent=False)
        va = VirtualArray(2, 2, cfg)
        async with va, Host(va.host) as host:
            await enumerate_array(host, 2, 2)
            await host.request(m.SetPose(0.5, 0.15, 80.0), fp.tile_address(1, 1))
            await host.request(m.Vibrate(5.0, 8.0), fp.tile_address(0, 1))
            await asyncio.sleep(1.0)
            q = va.motors.q.copy()
        return q, va.setpoint_log[(1, 1)]

    return run_virtual(main)


def test_shared_ticker_and_own_timers_give_the_same_run() -> None:
    """Every tile boots at the same loop time, so the two clocks tick in phase."""
    q_shared, log_shared = _scenario(True)
    q_own, log_own = _scenario(False)
    np.testing.assert_array_equal(q_shared, q_own)
    assert log_shared == log_own
    assert len(log_shared) > 250
