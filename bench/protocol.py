"""Benchmark: firmware_proto codec throughput and wire sizes.

Usage: ``python bench/protocol.py [--out out/bench] [--seconds 1.0]``

Measures, on one core, encode+decode round trips per second of a SetPose frame
(target ≥ 100 k/s: twice the 51 200 frames/s of 50 Hz state from a 32×32 array)
and of a worst-case StateReport, each also as a ratio against a baseline
measured in the same run (msgpack pack+unpack of the same body plus one
zlib.crc32 — the floor any design with a msgpack body pays). Reports bytes on
the wire per SetPose and per StateReport frame and their wire time at 1 Mbaud
8N1, prints everything and writes ``<out>/protocol.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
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


def rate(fn: Callable[[], object], seconds: float) -> float:
    """Calls per second of ``fn``: best of 5 timed batches sized to ``seconds`` / 5."""
    n = 1000
    while True:  # calibrate a batch to ~seconds/5
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds / 5 or n > 10_000_000:
            break
        n *= 2
    best = dt
    for _ in range(4):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def measure(message: fp.Message, seconds: float) -> dict[str, Any]:
    """Round-trip and baseline rates for one message."""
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

    rt = rate(round_trip, seconds)
    enc = rate(lambda: fp.encode(message), seconds)
    dec = rate(lambda: decoder.feed(frame), seconds)
    base = rate(baseline, seconds)
    return {
        "wire_bytes": len(frame),
        "wire_time_us_1mbaud": wire_time_s(len(frame), DEFAULT_BAUD) * 1e6,
        "round_trips_per_s": rt,
        "encodes_per_s": enc,
        "decodes_per_s": dec,
        "baseline_per_s": base,
        "round_trip_cost_vs_baseline": base / rt,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0 (figures are reported, not judged, except the target)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/bench"))
    p.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    args = p.parse_args(argv)

    by_name = {type(m.body).__name__: m for m in examples()}
    results = {
        "set_pose": measure(by_name["SetPose"], args.seconds),
        "state_report": measure(by_name["StateReport"], args.seconds),
    }
    budget = [
        {"name": b.name, "wire_bytes": b.wire_bytes, "frames_per_s": b.frames_per_s}
        for b in link_budget()
    ]
    sp = results["set_pose"]
    report = {
        "python": sys.version.split()[0],
        "machine": platform.machine(),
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
            f"cost ×{r['round_trip_cost_vs_baseline']:.2f}"
        )
    verdict = "meets" if report["set_pose_meets_target"] else "MISSES"
    print(f"set-pose round trips {sp['round_trips_per_s']:.0f}/s {verdict} the 100 k/s target")
    for n, hz in report["max_stream_rate_hz_per_tile"].items():
        print(f"  {n}×{n} array: ≤ {hz:.2f} Hz StateReport per tile through one 1 Mbaud link")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "protocol.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out / 'protocol.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
