"""Benchmark: cost of the tile agent per tile-tick, in virtual time.

Usage: ``python bench/agent_tick.py [--out out/bench] [--sizes 2,4,8,16,32] [--seconds 1.0]``

Runs an idle N×N virtual array (agents exchanging NeighbourPose/LinkState on
every link, setpoint loops at 250 Hz) under ``looptime`` (one no-op cycle per
clock jump, as :func:`sim.virtual_array.run_virtual`) for ``--seconds`` of
simulated time and reports µs per tile-tick — wall clock and this process's
CPU time (they differ on a shared machine) — in four variants:

* ``null/own``    — a do-nothing motor driver, each agent on its own
  :class:`tilenet.agent.ticker.DeadlineTimer`;
* ``null/shared`` — a do-nothing driver, every agent ticked by the array's
  :class:`tilenet.agent.ticker.SharedTicker` (the virtual array's default);
* ``sim/own`` and ``sim/shared`` — the same with the :class:`sim.motors`
  motor model, i.e. what a virtual array costs.

Each figure is also given as a ratio against a baseline measured in the same
run: N·N bare asyncio tasks sleeping to absolute 4 ms deadlines (the floor of
"one asyncio task per tile"). Prints a table and writes ``<out>/agent_tick.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import looptime
import numpy as np
from numpy.typing import NDArray

from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.motor_driver import Calibration

PERIOD = 1 / 250


class NullDriver:
    """A MotorDriver that holds whatever it is told, at no cost."""

    def __init__(self, theta: NDArray[np.float64]) -> None:
        self._theta = np.asarray(theta, dtype=np.float64)
        self._cal = Calibration.identity()
        self.energised = True

    def command(
        self, theta: NDArray[np.float64], velocity_ff: NDArray[np.float64], now: float
    ) -> None:
        self._theta = theta

    def read_angles(self, now: float) -> NDArray[np.float64]:
        return self._theta

    def read_raw_angles(self, now: float) -> NDArray[np.float64]:
        return self._theta

    def energise(self, on: bool, now: float) -> None:
        self.energised = on

    @property
    def calibration(self) -> Calibration:
        return self._cal

    def set_calibration(self, cal: Calibration) -> None:
        self._cal = cal


def _run(coro_fn: Any) -> tuple[float, Any]:
    loop = looptime.new_event_loop(start=0, noop_cycles=1)
    try:
        t0 = time.perf_counter()
        result = loop.run_until_complete(coro_fn())
        return time.perf_counter() - t0, result
    finally:
        loop.close()


def baseline_us(n_tasks: int, seconds: float) -> float:
    """µs of wall time per task-tick for bare tasks sleeping to absolute deadlines."""

    async def ticker(end: float) -> int:
        loop = asyncio.get_running_loop()
        t0, k = loop.time(), 0
        while t0 + (k + 1) * PERIOD <= end:
            k += 1
            await asyncio.sleep(t0 + k * PERIOD - loop.time())
        return k

    async def main() -> int:
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(ticker(seconds)) for _ in range(n_tasks)]
        return sum(t.result() for t in tasks)

    wall, ticks = _run(main)
    return float(wall / ticks * 1e6)


def agent_us(n: int, seconds: float, *, null: bool, shared: bool) -> dict[str, float]:
    async def main() -> tuple[float, float, int]:
        va = VirtualArray(n, n, VirtualArrayConfig(shared_ticker=shared))
        for rc, agent in va.tiles():
            if null:
                agent.driver = NullDriver(va.drivers[rc].read_angles(0.0))
        async with va:
            ticks0 = sum(a.counters.ticks for _, a in va.tiles())
            w0, c0 = time.perf_counter(), time.process_time()
            await asyncio.sleep(seconds)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            ticks = sum(a.counters.ticks for _, a in va.tiles()) - ticks0
        return wall, cpu, ticks

    _, (wall, cpu, ticks) = _run(main)
    return {
        "us_per_tile_tick": wall / ticks * 1e6,
        "cpu_us_per_tile_tick": cpu / ticks * 1e6,
        "sim_s_per_wall_s": seconds / wall,
        "sim_s_per_cpu_s": seconds / cpu,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--sizes", default="2,4,8,16,32")
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per run")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    rows: list[dict[str, Any]] = []
    print(
        f"{'N×N':>6} {'variant':>12} {'µs/tile-tick':>13} {'(cpu)':>7} {'× baseline':>11} "
        f"{'sim s/wall s':>13} {'(cpu)':>7}"
    )
    for n in sizes:
        seconds = args.seconds if n < 32 else min(args.seconds, 0.5)
        base = baseline_us(n * n, seconds)
        for null in (True, False):
            for shared in (False, True):
                variant = f"{'null' if null else 'sim'}/{'shared' if shared else 'own'}"
                fig = agent_us(n, seconds, null=null, shared=shared)
                ratio = fig["us_per_tile_tick"] / base
                rows.append(
                    {"n": n, "variant": variant, "baseline_us": base, "ratio": ratio, **fig}
                )
                print(
                    f"{n:>3}×{n:<2} {variant:>12} {fig['us_per_tile_tick']:>13.1f} "
                    f"{fig['cpu_us_per_tile_tick']:>7.1f} {ratio:>11.2f} "
                    f"{fig['sim_s_per_wall_s']:>13.2f} {fig['sim_s_per_cpu_s']:>7.2f}"
                )
    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "benchmark": "agent_tick",
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "setpoint_rate_hz": 1 / PERIOD,
        "results": rows,
    }
    (args.out / "agent_tick.json").write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out / 'agent_tick.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
