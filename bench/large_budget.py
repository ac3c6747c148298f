"""Benchmark: the link budget of one USB root, measured in the virtual array (32×32).

Usage: ``python bench/large_budget.py [--out out/bench] [--size 32] [--seconds 20]
[--rate 10]``

The array is enumerated from the host with its size (Enumerate rows × cols, so
every tile computes the stream cap of :func:`firmware_proto.budget.max_stream_rate_hz`
for N² tiles sharing the root link), then every tile is asked by broadcast to
stream StateReport at ``--rate`` Hz. Over ``--seconds`` simulated seconds:

* **StateReports per tile per second** received by the host (median, min and
  max over tiles, and the total) against the cap every tile was granted
  (GetConfig STREAM_RATE of the farthest tile) and the wire bound of the root
  link (frames/s of worst-case StateReports at the link baud, divided by N²);
* **command latency to the farthest tile** (Ping round trip, simulated s) while
  the array streams, and again after the stream is stopped, against the
  store-and-forward wire bound 2 · hops · frame time.

Several roots (issue 14, point 3) are not built: 1 root only. Writes
``<out>/large_budget.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, LOCAL, tile_address
from firmware_proto.budget import max_stream_rate_hz
from firmware_proto.enums import ConfigKey
from firmware_proto.session import HostSession
from firmware_proto.timing import wire_time_s
from sim.virtual_array import VirtualArray, run_virtual
from tilenet.host import DEFAULT_RETRY, ArrayClient

PINGS = 10


async def _pings(client: ArrayClient, far: tuple[int, int]) -> list[float]:
    rtts = []
    for i in range(PINGS):
        _, rtt = await client.ping(far, nonce=i)
        rtts.append(rtt)
        await asyncio.sleep(0.1)
    return rtts


def run(n: int, seconds: float, rate: float) -> dict[str, Any]:
    out: dict[str, Any] = {"n": n, "requested_hz": rate}

    async def main() -> None:
        loop = asyncio.get_running_loop()
        va = VirtualArray(n, n)
        out["chatter"] = va.config.agent.chatter
        async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
            await session.command(m.Enumerate(0, 0, 0, n, n), dst=LOCAL)
            session.root = tile_address(0, 0)
            await asyncio.sleep(1.0 + 0.05 * n)
            client = ArrayClient(session, grid=(n, n))
            far = (n - 1, n - 1)
            await session.send(session.make(m.StreamState(rate), dst=BROADCAST))
            await asyncio.sleep(1.0)
            out["granted_hz"] = await client.get_config(far, ConfigKey.STREAM_RATE)
            session.drain_unsolicited()
            w0, c0, t0 = time.perf_counter(), time.process_time(), loop.time()
            counts: Counter[int] = Counter()
            streaming_rtts = await _pings(client, far)
            while loop.time() - t0 < seconds:
                await asyncio.sleep(0.1)
                for msg in session.drain_unsolicited():
                    if isinstance(msg.body, m.StateReport):
                        counts[msg.src] += 1
            sim = loop.time() - t0
            out["wall_s"], out["cpu_s"] = time.perf_counter() - w0, time.process_time() - c0
            await session.send(session.make(m.StreamState(0.0), dst=BROADCAST))
            await asyncio.sleep(1.0)
            idle_rtts = await _pings(client, far)
            out["unsolicited_dropped"] = session.stats.unsolicited_dropped
            out["tx_dropped_root_usb"] = va.agent(0, 0).state.ports[fp.Port.USB].tx_dropped
        per_tile = [counts.get(tile_address(r, c), 0) / sim for r in range(n) for c in range(n)]
        ping = fp.encode(fp.Message(m.Ping(0), seq=1, src=fp.HOST, dst=1))
        hops = 2 * (n - 1)
        state_frames = frames_per_second_state(va.config.baud)
        out.update(
            simulated_s=sim,
            reports_per_tile_per_s_median=statistics.median(per_tile),
            reports_per_tile_per_s_min=min(per_tile),
            reports_per_tile_per_s_max=max(per_tile),
            reports_total_per_s=sum(per_tile),
            cap_formula_hz=max_stream_rate_hz(n * n, va.config.baud),
            root_link_bound_per_tile_hz=state_frames / (n * n),
            ping_rtt_streaming_s=streaming_rtts,
            ping_rtt_idle_s=idle_rtts,
            ping_wire_bound_s=2 * hops * wire_time_s(len(ping), va.config.baud),
        )

    run_virtual(main)
    return out


def frames_per_second_state(baud: float) -> float:
    """Worst-case StateReports per second one link carries at ``baud``."""
    return max_stream_rate_hz(1, baud, 1.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--size", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate", type=float, default=10.0)
    args = parser.parse_args(argv)
    if not 2 <= args.size <= 64 or not args.seconds > 0 or not args.rate > 0:
        parser.error("size must be 2..64, seconds and rate > 0")
    load = os.getloadavg()
    result = run(args.size, args.seconds, args.rate)
    result["load_average_before"] = load
    result["load_average_after"] = os.getloadavg()
    print(json.dumps(result, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "large_budget.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
