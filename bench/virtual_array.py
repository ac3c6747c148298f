"""Benchmark: the virtual array — speed, broadcast latency against the wire bound, memory.

Usage: ``python bench/virtual_array.py [--out out/bench] [--sizes 2,4,8,16,32]
[--seconds 2.0] [--big-seconds 1.0]``

For each N×N array (enumerated from the host, then idle: agents exchanging
NeighbourPose/LinkState, setpoint loops at the default 250 Hz, motors
integrated in one bank) run in virtual time (:func:`sim.virtual_array.run_virtual`:
``looptime`` with one no-op cycle per clock jump):

* **µs per tile-tick** = wall time of the measured window / setpoint ticks of
  every tile in it, and **simulated seconds per wall second** (target: 8×8 ≥ 2,
  i.e. twice real time), each also from this process's CPU time (another
  process on the machine slows the wall clock, not the CPU figure).
  ``--seconds`` simulated seconds per run, ``--big-seconds`` for N ≥ 16 (keep
  32×32 short). The default configuration (every agent ticked by the array's
  shared ticker: one wake-up per period) and ``shared_ticker=False`` (each agent
  on its own deadline timer, one timer handle per tile per tick) are timed.
  Baseline measured in the same run: N² bare asyncio tasks sleeping to absolute
  4 ms deadlines (the floor of "one task per tile"), as a ratio.
* **Broadcast latency to the farthest tile**: from the root tile receiving a
  broadcast Commit from USB to the farthest tile (2(N−1) hops) receiving its
  copy, against the store-and-forward wire bound hops × frame bits / baud
  (10 bits per byte, 8N1), as a ratio (target ≤ 1.2). Median and worst of
  ``--repeats`` broadcasts, 40 ms apart.
* **Peak memory per tile** (tracemalloc peak while building and running the
  array for 0.3 simulated s, divided by N²) for N ≤ 16 (tracemalloc slows
  everything ~5×, so the timing runs do not use it).

Prints a table and writes ``<out>/virtual_array.json`` (with the machine's
load average before and after, which says how far wall figures can be trusted).
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import platform
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.timing import wire_time_s
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent import AgentConfig

TARGET_8X8_REALTIME = 2.0
TARGET_BROADCAST_RATIO = 1.2
PERIOD = 1.0 / AgentConfig().setpoint_rate_hz


def _timed(main: Callable[[], Coroutine[Any, Any, tuple[float, int]]]) -> tuple[float, int]:
    gc.collect()
    return run_virtual(main)


def _clocks() -> tuple[float, float]:
    """(wall, this process's CPU) seconds — on a shared machine they differ."""
    return time.perf_counter(), time.process_time()


async def _enumerate(va: VirtualArray, n: int) -> None:
    """Enumerate from the host (the array is then as a coordinator would find it)."""
    enum = fp.Message(
        m.Enumerate(0, 0, 0, n, n), seq=1, src=fp.HOST, dst=fp.LOCAL, flags=fp.Flags.ACK_REQUESTED
    )
    await va.host.send(fp.encode(enum))
    await asyncio.sleep(0.3 + 0.01 * n)


def speed(n: int, seconds: float, *, shared: bool) -> dict[str, float]:
    cpu = [0.0]

    async def main() -> tuple[float, int]:
        va = VirtualArray(n, n, VirtualArrayConfig(shared_ticker=shared))
        async with va:
            await _enumerate(va, n)
            ticks0 = sum(a.counters.ticks for _, a in va.tiles())
            w0, c0 = _clocks()
            await asyncio.sleep(seconds)
            w1, c1 = _clocks()
            cpu[0] = c1 - c0
            ticks = sum(a.counters.ticks for _, a in va.tiles()) - ticks0
        return w1 - w0, ticks

    wall, ticks = _timed(main)
    return {
        "us_per_tile_tick": wall / ticks * 1e6,
        "sim_s_per_wall_s": seconds / wall,
        "cpu_us_per_tile_tick": cpu[0] / ticks * 1e6,
        "sim_s_per_cpu_s": seconds / cpu[0],
        "ticks": ticks,
        "wall_s": wall,
        "cpu_s": cpu[0],
    }


def bare_tasks(n_tasks: int, seconds: float) -> float:
    """µs per wake-up of ``n_tasks`` tasks sleeping to absolute PERIOD deadlines."""

    async def main() -> tuple[float, int]:
        loop = asyncio.get_running_loop()
        count = [0]

        async def sleeper(end: float) -> None:
            t0 = loop.time()
            k = 0
            while loop.time() < end:
                k += 1
                await asyncio.sleep(max(0.0, t0 + k * PERIOD - loop.time()))
                count[0] += 1

        t0 = time.perf_counter()
        async with asyncio.TaskGroup() as tg:
            end = loop.time() + seconds
            for _ in range(n_tasks):
                tg.create_task(sleeper(end))
        return time.perf_counter() - t0, count[0]

    wall, wakeups = _timed(main)
    return wall / wakeups * 1e6


def broadcast_latency(n: int, repeats: int) -> dict[str, float]:
    """Root receipt → farthest receipt of a broadcast Commit, against the wire bound."""

    async def main() -> tuple[list[float], int, int, float]:
        va = VirtualArray(n, n)
        root, far = va.agent(0, 0), va.agent(n - 1, n - 1)
        seen: dict[str, dict[int, float]] = {"root": {}, "far": {}}

        def hook(agent: Any, key: str) -> None:
            # The reader calls agent._on_message for every decoded frame.
            original = agent._on_message

            def on_message(ps: Any, msg: fp.Message, now: float) -> None:
                if msg.dst == fp.BROADCAST and msg.src == fp.HOST:
                    seen[key].setdefault(msg.seq, now)
                original(ps, msg, now)

            agent._on_message = on_message

        hook(root, "root")
        hook(far, "far")
        latencies: list[float] = []
        async with va:
            await _enumerate(va, n)
            frame_bytes = 0
            for i in range(repeats):
                msg = fp.Message(m.Commit(999, 0), seq=1000 + i, src=fp.HOST, dst=fp.BROADCAST)
                frame = fp.encode(msg)
                frame_bytes = len(frame)
                await va.host.send(frame)
                await asyncio.sleep(0.04)
                latencies.append(seen["far"][1000 + i] - seen["root"][1000 + i])
        return latencies, frame_bytes, 2 * (n - 1), va.config.baud

    latencies, frame_bytes, hops, baud = run_virtual(main)
    bound = hops * wire_time_s(frame_bytes, baud)
    return {
        "hops": hops,
        "frame_bytes": frame_bytes,
        "bound_us": bound * 1e6,
        "median_us": statistics.median(latencies) * 1e6,
        "worst_us": max(latencies) * 1e6,
        "median_ratio": statistics.median(latencies) / bound if bound else float("nan"),
        "worst_ratio": max(latencies) / bound if bound else float("nan"),
    }


def memory_per_tile(n: int) -> float:
    """tracemalloc peak (bytes) while building and running an N×N array, per tile."""

    async def main() -> tuple[float, int]:
        tracemalloc.start()
        tracemalloc.reset_peak()
        va = VirtualArray(n, n)
        async with va:
            await _enumerate(va, n)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return float(peak), 0

    gc.collect()
    peak, _ = run_virtual(main)
    return peak / (n * n)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--sizes", default="2,4,8,16,32")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated s per run, N < 16")
    parser.add_argument("--big-seconds", type=float, default=1.0, help="simulated s, N ≥ 16")
    parser.add_argument("--repeats", type=int, default=10, help="broadcasts per size")
    parser.add_argument("--memory-max", type=int, default=16, help="largest N for tracemalloc")
    args = parser.parse_args(argv)
    try:
        args.sizes = [int(s) for s in args.sizes.split(",") if s]
    except ValueError:
        parser.error(f"--sizes: expected e.g. 2,4,8, got {args.sizes!r}")
    bad_size = any(not 1 <= s <= 64 for s in args.sizes)
    if bad_size or not args.seconds > 0 or not args.big_seconds > 0:
        parser.error("sizes must be 1..64 and seconds > 0")
    return args


def _measure(n: int, args: argparse.Namespace) -> dict[str, Any]:
    """Every figure of one N×N array (one row of the table)."""
    seconds = args.seconds if n < 16 else args.big_seconds
    shared = speed(n, seconds, shared=True)
    bare = bare_tasks(n * n, min(seconds, 1.0))
    return {
        "n": n,
        "tiles": n * n,
        "simulated_s": seconds,
        "default": shared,
        "shared_ticker": shared,
        "own_timer": speed(n, seconds, shared=False),
        "bare_task_us_per_wakeup": bare,
        "us_per_tile_tick_vs_bare_task": shared["us_per_tile_tick"] / bare,
        "broadcast": broadcast_latency(n, args.repeats) if n > 1 else None,
        "peak_bytes_per_tile": memory_per_tile(n) if n <= args.memory_max else None,
    }


_HEADER = (
    "wall = elapsed time; cpu = this process's CPU time (differs on a loaded machine);\n"
    "default = shared ticker; own = one deadline timer per tile\n"
    f"{'N×N':>6} {'µs/tile-tick':>13} {'(cpu)':>7} {'own':>6} {'(cpu)':>6} "
    f"{'bare task':>10} {'ratio':>6} {'sim s/wall s':>13} {'(cpu)':>6} {'own':>6} "
    f"{'(cpu)':>6} {'bcast µs':>9} {'bound µs':>9} {'ratio':>6} {'worst':>6} {'kB/tile':>8}"
)


def _print_row(row: dict[str, Any]) -> None:
    n, shared, own = row["n"], row["default"], row["own_timer"]
    bare = row["bare_task_us_per_wakeup"]
    nan = float("nan")
    b = row["broadcast"] or {}
    mem = row["peak_bytes_per_tile"]
    print(
        f"{n:>3}×{n:<2} {shared['us_per_tile_tick']:>13.1f} "
        f"{shared['cpu_us_per_tile_tick']:>7.1f} {own['us_per_tile_tick']:>6.1f} "
        f"{own['cpu_us_per_tile_tick']:>6.1f} {bare:>10.2f} "
        f"{shared['us_per_tile_tick'] / bare:>6.1f} {shared['sim_s_per_wall_s']:>13.2f} "
        f"{shared['sim_s_per_cpu_s']:>6.2f} {own['sim_s_per_wall_s']:>6.2f} "
        f"{own['sim_s_per_cpu_s']:>6.2f} "
        f"{b.get('median_us', nan):>9.1f} {b.get('bound_us', nan):>9.1f} "
        f"{b.get('median_ratio', nan):>6.3f} {b.get('worst_ratio', nan):>6.3f} "
        f"{(mem or nan) / 1024:>8.1f}",
        flush=True,
    )


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The 8×8 real-time figures and the worst broadcast ratio, against their targets."""
    summary: dict[str, Any] = {}
    eight = next((r for r in rows if r["n"] == 8), None)
    if eight is not None:
        rt = eight["default"]["sim_s_per_wall_s"]
        summary["8x8_sim_s_per_wall_s"] = rt
        summary["8x8_sim_s_per_cpu_s"] = eight["default"]["sim_s_per_cpu_s"]
        summary["8x8_own_timer_sim_s_per_wall_s"] = eight["own_timer"]["sim_s_per_wall_s"]
        summary["8x8_own_timer_sim_s_per_cpu_s"] = eight["own_timer"]["sim_s_per_cpu_s"]
        summary["8x8_meets_target"] = rt >= TARGET_8X8_REALTIME
    ratios = [r["broadcast"]["worst_ratio"] for r in rows if r["broadcast"]]
    if ratios:
        summary["broadcast_worst_ratio"] = max(ratios)
        summary["broadcast_meets_target"] = max(ratios) <= TARGET_BROADCAST_RATIO
    return summary


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    load_before = os.getloadavg()
    print(
        f"load average {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f} on "
        f"{os.cpu_count()} CPUs\n{_HEADER}"
    )
    rows: list[dict[str, Any]] = []
    for n in args.sizes:
        rows.append(_measure(n, args))
        _print_row(rows[-1])
    summary = _summary(rows)
    load_after = os.getloadavg()
    print(f"load average {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f} after")
    print(json.dumps(summary))
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "virtual_array",
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": load_after,
        "setpoint_rate_hz": 1.0 / PERIOD,
        "targets": {
            "8x8_sim_s_per_wall_s": TARGET_8X8_REALTIME,
            "broadcast_ratio": TARGET_BROADCAST_RATIO,
        },
        "summary": summary,
        "sizes": rows,
    }
    path = args.out / "virtual_array.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
