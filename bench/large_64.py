"""Benchmark: the largest array (64×64 by default) from the host's side, in virtual time.

Usage: ``python bench/large_64.py [--out out/bench] [--size 64] [--rest 60]
[--chatter default|periodic|change]``

One run of :func:`sim.virtual_time.run_virtual`: build the N×N virtual array
(default configuration: quiescent tiles; more than 256 tiles → change-driven
chatter), enumerate it through the host's own client
(:meth:`tilenet.host.ArrayClient.enumerate` over a :class:`HostSession` on the
USB link), poll until every tile holds an address (simulated time to enumerate
all), Ping the farthest tile (N−1, N−1) and time the answer (simulated round
trip against the store-and-forward wire bound, 2·hops × frame time each way),
then ``--rest`` simulated seconds at rest. Wall and CPU seconds of every phase,
frames received per tile per second at rest. Writes ``<out>/large_<N>.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.session import HostSession
from firmware_proto.timing import wire_time_s
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent import AgentConfig
from tilenet.host import DEFAULT_RETRY, ArrayClient


class Phases:
    """Wall and CPU seconds per named phase."""

    def __init__(self) -> None:
        self.rows: dict[str, dict[str, float]] = {}
        self._t = (time.perf_counter(), time.process_time())

    def mark(self, name: str, **extra: float) -> None:
        w, c = time.perf_counter(), time.process_time()
        self.rows[name] = {"wall_s": w - self._t[0], "cpu_s": c - self._t[1], **extra}
        self._t = (w, c)


def _config(chatter: str) -> VirtualArrayConfig:
    if chatter == "periodic":
        return VirtualArrayConfig(change_chatter_above=None)
    if chatter == "change":
        return VirtualArrayConfig(agent=AgentConfig.change_driven())
    return VirtualArrayConfig()


def run(n: int, rest: float, chatter: str) -> dict[str, Any]:
    out: dict[str, Any] = {"n": n}

    async def main() -> None:
        loop = asyncio.get_running_loop()
        ph = Phases()
        va = VirtualArray(n, n, _config(chatter))
        out["chatter"] = va.config.agent.chatter
        ph.mark("build")
        async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
            client = ArrayClient(session)
            t0 = loop.time()
            await client.enumerate(settle_s=0.0)
            while sum(a.state.enumerated for _, a in va.tiles()) < n * n:
                await asyncio.sleep(0.1)
                if loop.time() - t0 > 120:
                    break
            enumerated = sum(a.state.enumerated for _, a in va.tiles())
            ph.mark("enumerate", sim_s=loop.time() - t0, tiles=enumerated)
            t1 = loop.time()
            pong, rtt = await client.ping((n - 1, n - 1), nonce=0xC0FFEE)
            hops = 2 * (n - 1)
            frame = len(fp.encode(fp.Message(m.Ping(0xC0FFEE), seq=1, src=fp.HOST, dst=1)))
            bound = 2 * hops * wire_time_s(frame, va.config.baud)
            ph.mark(
                "ping_farthest",
                sim_s=loop.time() - t1,
                rtt_s=rtt,
                wire_bound_s=bound,
                nonce_ok=float(pong.nonce == 0xC0FFEE),
            )
            rx0 = sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values())
            ticks0 = sum(a.counters.ticks for _, a in va.tiles())
            t2 = loop.time()
            await asyncio.sleep(rest)
            rx = sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values()) - rx0
            ticks = sum(a.counters.ticks for _, a in va.tiles()) - ticks0
            sim = loop.time() - t2
            ph.mark(
                "rest",
                sim_s=sim,
                frames_per_tile_per_s=rx / (n * n) / sim,
                ticks_run_fraction=ticks / (n * n * sim * va.config.agent.setpoint_rate_hz),
            )
            up = sum(len(a.state.links_up) for _, a in va.tiles())
            out["links_up_after_rest"] = up
            out["links_expected"] = 4 * n * (n - 1)
        ph.mark("close")
        out["phases"] = ph.rows

    run_virtual(main)
    rest_row = out["phases"]["rest"]
    rest_row["sim_s_per_wall_s"] = rest_row["sim_s"] / rest_row["wall_s"]
    rest_row["sim_s_per_cpu_s"] = rest_row["sim_s"] / rest_row["cpu_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--rest", type=float, default=60.0)
    parser.add_argument("--chatter", choices=("default", "periodic", "change"), default="default")
    args = parser.parse_args(argv)
    if not 2 <= args.size <= 64 or not args.rest > 0:
        parser.error("size must be 2..64 and rest > 0")
    load = os.getloadavg()
    result = run(args.size, args.rest, args.chatter)
    result["load_average_before"] = load
    result["load_average_after"] = os.getloadavg()
    print(json.dumps(result, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"large_{args.size}.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
