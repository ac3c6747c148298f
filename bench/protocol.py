"""Benchmark: firmware_proto codec throughput and wire sizes.

Usage: ``python bench/protocol.py [--out out/bench] [--seconds 1.0]``

Measures, on one core, encode+decode round trips per second of a SetPose frame
(target ≥ 100 k/s: twice the 51 200 frames/s of 50 Hz state from a 32×32 array)
and of a worst-case StateReport, each also as a ratio against a baseline
measured in the same run (msgpack.packb + unpackb of the same body plus one
zlib.crc32 — the floor any design with a msgpack body pays). The functions are
timed in interleaved rounds so the ratio holds on a loaded machine; the
absolute rates (best round) move with the load, which the report records.
Reports bytes on the wire per SetPose and per StateReport frame and their wire
time at 1 Mbaud 8N1, prints everything and writes ``<out>/protocol.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack

import firmware_proto as fp
from firmware_proto.budget import link_budget, max_stream_rate_hz
from firmware_proto.constants import DEFAULT_BAUD
from firmware_proto.examples import examples
from firmware_proto.timing import wire_time_s

TARGET_ROUND_TRIPS_PER_S = 100_000
#: Timed rounds per measurement (each times every function once).
ROUNDS = 10


def _batch_size(fn: Callable[[], object], seconds: float) -> int:
    """Calls of ``fn`` that take about ``seconds``."""
    n = 1000
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds or n > 10_000_000:
            return max(1000, int(n * seconds / dt))
        n *= 2


def _time_batch(fn: Callable[[], object], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def interleaved_rates(
    fns: dict[str, Callable[[], object]], seconds: float, rounds: int = ROUNDS
) -> dict[str, list[float]]:
    """Calls per second of each function, one timed batch of each per round.

    Why interleaved: the machine is shared, and its load changes over seconds.
    Timing every function once per round, back to back, exposes them to the
    same load, so a per-round ratio is far steadier than a ratio of rates
    measured one after the other. Each batch lasts about ``seconds / rounds``.
    """
    sizes = {k: _batch_size(fn, seconds / rounds) for k, fn in fns.items()}
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            out[k].append(_time_batch(fn, sizes[k]))
    return out


def measure(message: fp.Message, seconds: float) -> dict[str, Any]:
    """Round-trip and baseline rates for one message (best round, and median cost ratio)."""
    decoder = fp.Decoder()
    frame = fp.encode(message)
    (back,) = decoder.feed(frame)
    assert back == message, "round trip failed"

    def round_trip() -> object:
        return decoder.feed(fp.encode(message))

    wire = message.body.to_wire()

    def baseline() -> object:
        b = msgpack.packb(wire, use_single_float=True)
        zlib.crc32(b)
        return msgpack.unpackb(b)

    r = interleaved_rates(
        {
            "round_trip": round_trip,
            "baseline": baseline,
            "encode": lambda: fp.encode(message),
            "decode": lambda: decoder.feed(frame),
        },
        seconds,
    )
    # Cost of one round trip in baselines, per round (same load); the median is the figure.
    costs = [b / rt for b, rt in zip(r["baseline"], r["round_trip"], strict=True)]
    return {
        "wire_bytes": len(frame),
        "wire_time_us_1mbaud": wire_time_s(len(frame), DEFAULT_BAUD) * 1e6,
        "round_trips_per_s": max(r["round_trip"]),
        "round_trips_per_s_median": statistics.median(r["round_trip"]),
        "encodes_per_s": max(r["encode"]),
        "decodes_per_s": max(r["decode"]),
        "baseline_per_s": max(r["baseline"]),
        "round_trip_cost_vs_baseline": statistics.median(costs),
        "round_trip_cost_vs_baseline_per_round": costs,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0 (figures are reported, not judged, except the target)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/bench"))
    p.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    args = p.parse_args(argv)

    by_name = {type(m.body).__name__: m for m in examples()}
    load_start = os.getloadavg()
    results = {
        "set_pose": measure(by_name["SetPose"], args.seconds),
        "state_report": measure(by_name["StateReport"], args.seconds),
    }
    load_end = os.getloadavg()
    budget = [
        {"name": b.name, "wire_bytes": b.wire_bytes, "frames_per_s": b.frames_per_s}
        for b in link_budget()
    ]
    sp = results["set_pose"]
    report = {
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        # 1/5/15-minute load averages: absolute rates are only comparable at equal load.
        "loadavg_start": load_start,
        "loadavg_end": load_end,
        "target_round_trips_per_s": TARGET_ROUND_TRIPS_PER_S,
        "set_pose_meets_target": sp["round_trips_per_s"] >= TARGET_ROUND_TRIPS_PER_S,
        "results": results,
        "link_budget_1mbaud": budget,
        "max_stream_rate_hz_per_tile": {
            str(n): max_stream_rate_hz(n * n) for n in (1, 2, 4, 8, 16, 32)
        },
    }
    for name, r in results.items():
        print(
            f"{name:13s} {r['wire_bytes']:4d} B on the wire, {r['wire_time_us_1mbaud']:7.1f} µs "
            f"at 1 Mbaud | round trip {r['round_trips_per_s'] / 1e3:7.1f} k/s "
            f"(encode {r['encodes_per_s'] / 1e3:.1f} k/s, decode {r['decodes_per_s'] / 1e3:.1f} "
            f"k/s) | baseline {r['baseline_per_s'] / 1e3:.1f} k/s, "
            f"cost ×{r['round_trip_cost_vs_baseline']:.2f} baselines (median of {ROUNDS} rounds)"
        )
    verdict = "meets" if report["set_pose_meets_target"] else "MISSES"
    print(
        f"set-pose round trips {sp['round_trips_per_s']:.0f}/s best round, "
        f"{sp['round_trips_per_s_median']:.0f}/s median: {verdict} the 100 k/s target "
        f"(load average {load_start[0]:.2f} → {load_end[0]:.2f} "
        f"on {os.cpu_count()} CPUs)"
    )
    for n, hz in report["max_stream_rate_hz_per_tile"].items():
        print(f"  {n}×{n} array: ≤ {hz:.2f} Hz StateReport per tile through one 1 Mbaud link")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "protocol.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out / 'protocol.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
