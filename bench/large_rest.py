"""Benchmark: a large virtual array at rest — speed, chatter, and the cost of a frame.

Usage: ``python bench/large_rest.py [--out out/bench] [--sizes 8,16,32,64]
[--seconds 2.0] [--big-seconds 1.0] [--label before] [--quiescent on|off|default]
[--chatter periodic|change|default] [--keepalive 2.0]``

For each N×N array, built with the default configuration (or the switches
given), enumerated from the host (Enumerate on USB, 0.3 + 0.01·N simulated s),
then left at rest for ``--seconds`` simulated seconds (``--big-seconds`` for
N ≥ 32) under :func:`sim.virtual_time.run_virtual`:

* **simulated s per wall s** and per CPU s of this process (the machine is
  shared: the CPU figure is the one to compare between runs);
* **µs per tile-tick**: wall (and CPU) time of the window / (N² × window /
  setpoint period) — *nominal* tile-ticks, so a tile that does not tick still
  counts as one (the figure is the cost of one tile for one period, whatever it
  does); the ticks actually executed are given as ``ticks_run``;
* **frames received per tile per second** over every port (cardinal + USB);
* **µs per received frame**: a middle tile's received chunks are recorded during
  the window and replayed afterwards through the same receive path
  (``TileAgent._feed``), timed, divided by the frames they hold (NeighbourPose
  and LinkState at rest). Baseline measured in the same run: decoding the same
  chunks with a fresh ``firmware_proto.Decoder`` alone (ratio given).

Writes ``<out>/large_rest_<label>.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.codec import Decoder
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent import AgentConfig, TileAgent
from tilenet.agent.ports import PortState

RECORD_CHUNKS = 400
REPLAYS = 20


def _config(args: argparse.Namespace) -> VirtualArrayConfig:
    """The array's configuration: the defaults, or the switches asked for (if known)."""
    fields: dict[str, Any] = {}
    if args.chatter == "change":
        fields["agent"] = AgentConfig.change_driven(args.keepalive)
    elif args.chatter == "periodic":
        fields["change_chatter_above"] = None  # §9.4 chatter whatever the size
    if args.quiescent != "default":
        fields["quiescent"] = args.quiescent == "on"
    return VirtualArrayConfig(**fields)


async def enumerate_array(va: VirtualArray, n: int) -> None:
    """Enumerate from the host and wait for the wave to settle (simulated s)."""
    enum = fp.Message(
        m.Enumerate(0, 0, 0, n, n), seq=1, src=fp.HOST, dst=fp.LOCAL, flags=fp.Flags.ACK_REQUESTED
    )
    await va.host.send(fp.encode(enum))
    await asyncio.sleep(0.3 + 0.01 * n)


def _record(agent: TileAgent, into: list[tuple[PortState, bytes]]) -> None:
    """Keep the first RECORD_CHUNKS chunks ``agent`` receives (its reader calls _feed)."""
    original = agent._feed

    def feed(ps: PortState, chunk: bytes, now: float) -> None:
        if len(into) < RECORD_CHUNKS:
            into.append((ps, chunk))
        original(ps, chunk, now)

    agent._feed = feed  # type: ignore[method-assign]


def _replay_us_per_frame(
    agent: TileAgent, chunks: list[tuple[PortState, bytes]], now: float
) -> tuple[float, float, int]:
    """(µs per frame through the receive path, µs per frame decoding only, frames)."""
    if not chunks:
        return float("nan"), float("nan"), 0
    feed = type(agent)._feed
    rx0 = sum(ps.rx_frames for ps in agent.state.ports.values())
    t0 = time.process_time()
    for _ in range(REPLAYS):
        for ps, chunk in chunks:
            feed(agent, ps, chunk, now)
    cpu = time.process_time() - t0
    frames = sum(ps.rx_frames for ps in agent.state.ports.values()) - rx0
    t0 = time.process_time()
    decoded = 0
    for _ in range(REPLAYS):
        dec = Decoder()
        for _ps, chunk in chunks:
            decoded += len(dec.feed(chunk))
    dec_cpu = time.process_time() - t0
    per = cpu / frames * 1e6 if frames else float("nan")
    return per, dec_cpu / decoded * 1e6 if decoded else float("nan"), frames // REPLAYS


def rest(n: int, seconds: float, cfg: VirtualArrayConfig) -> dict[str, Any]:
    """Every at-rest figure of one N×N array."""
    out: dict[str, Any] = {}

    async def main() -> None:
        loop = asyncio.get_running_loop()
        build0 = time.perf_counter()
        va = VirtualArray(n, n, cfg)
        out["chatter_in_force"] = va.config.agent.chatter
        out["build_wall_s"] = time.perf_counter() - build0
        mid = va.agent(n // 2, n // 2)
        chunks: list[tuple[PortState, bytes]] = []
        async with va:
            e0 = time.perf_counter()
            await enumerate_array(va, n)
            out["enumerate_wall_s"] = time.perf_counter() - e0
            out["enumerated"] = sum(a.state.enumerated for _, a in va.tiles())
            ticks0 = sum(a.counters.ticks for _, a in va.tiles())
            rx0 = sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values())
            _record(mid, chunks)
            w0, c0 = time.perf_counter(), time.process_time()
            await asyncio.sleep(seconds)
            out["wall_s"] = time.perf_counter() - w0
            out["cpu_s"] = time.process_time() - c0
            out["ticks_run"] = sum(a.counters.ticks for _, a in va.tiles()) - ticks0
            out["frames_rx"] = (
                sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values()) - rx0
            )
            now = loop.time()
        per, dec, frames = _replay_us_per_frame(mid, chunks, now)
        out["us_per_rx_frame_cpu"] = per
        out["us_per_frame_decode_only_cpu"] = dec
        out["replayed_frames"] = frames

    gc.collect()
    run_virtual(main)
    tiles = n * n
    nominal = tiles * seconds * cfg.agent.setpoint_rate_hz
    out["chatter"] = out.pop("chatter_in_force")
    return {
        "n": n,
        "tiles": tiles,
        "simulated_s": seconds,
        "sim_s_per_wall_s": seconds / out["wall_s"],
        "sim_s_per_cpu_s": seconds / out["cpu_s"],
        "us_per_tile_tick": out["wall_s"] / nominal * 1e6,
        "cpu_us_per_tile_tick": out["cpu_s"] / nominal * 1e6,
        "ticks_run_fraction": out["ticks_run"] / nominal,
        "frames_per_tile_per_s": out["frames_rx"] / tiles / seconds,
        **out,
    }


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--sizes", default="8,16,32")
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--big-seconds", type=float, default=1.0)
    parser.add_argument("--label", default="run")
    parser.add_argument("--quiescent", choices=("on", "off", "default"), default="default")
    parser.add_argument("--chatter", choices=("periodic", "change", "default"), default="default")
    parser.add_argument("--keepalive", type=float, default=2.0, help="chatter=change, s")
    args = parser.parse_args(argv)
    try:
        args.sizes = [int(s) for s in args.sizes.split(",") if s]
    except ValueError:
        parser.error(f"--sizes: expected e.g. 8,16,32, got {args.sizes!r}")
    if any(not 2 <= s <= 64 for s in args.sizes) or not args.seconds > 0:
        parser.error("sizes must be 2..64 and seconds > 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    cfg = _config(args)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} on {os.cpu_count()} CPUs; label {args.label}")
    print(
        f"{'N×N':>6} {'sim s/wall s':>13} {'(cpu)':>7} {'µs/tile-tick':>13} {'(cpu)':>7} "
        f"{'ticks run':>10} {'frames/tile/s':>14} {'µs/frame':>9} {'decode':>7} {'enum s':>7}"
    )
    rows = []
    for n in args.sizes:
        row = rest(n, args.seconds if n < 32 else args.big_seconds, cfg)
        rows.append(row)
        print(
            f"{n:>3}×{n:<2} {row['sim_s_per_wall_s']:>13.3f} {row['sim_s_per_cpu_s']:>7.3f} "
            f"{row['us_per_tile_tick']:>13.2f} {row['cpu_us_per_tile_tick']:>7.2f} "
            f"{row['ticks_run_fraction']:>10.3f} {row['frames_per_tile_per_s']:>14.2f} "
            f"{row['us_per_rx_frame_cpu']:>9.1f} {row['us_per_frame_decode_only_cpu']:>7.1f} "
            f"{row['enumerate_wall_s']:>7.1f}",
            flush=True,
        )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"large_rest_{args.label}.json"
    path.write_text(
        json.dumps(
            {
                "benchmark": "large_rest",
                "label": args.label,
                "python": sys.version.split()[0],
                "machine": platform.machine(),
                "cpus": os.cpu_count(),
                "load_average_before": load,
                "load_average_after": os.getloadavg(),
                "quiescent": args.quiescent,
                "chatter": args.chatter,
                "keepalive_s": args.keepalive if args.chatter == "change" else None,
                "sizes": rows,
            },
            indent=2,
        )
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
