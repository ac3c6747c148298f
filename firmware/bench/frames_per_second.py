"""Benchmark: frames per second one tile handles, the C core against the Python agent.

Usage: ``python firmware/bench/frames_per_second.py [--frames 20000] [--out out/bench]``

Both get the same traffic, in the same order, on their USB port: an Enumerate (the tile
becomes the root of a 4×4 array), then a mix of Ping, GetState, SetPose (acked, poses
varying), GetConfig and broadcast Heartbeat, each under a fresh seq. Each frame is
decoded, routed, executed through the request table and answered (the reply encoded
and handed to the port). The C core is ``out/firmware/bench_tool`` (built with
``make -C firmware bench-tool``); the Python agent is ``tilenet.agent.TileAgent`` driven
through its receive path without an event loop, so neither side pays for I/O. One run,
wall clock; prints both figures and their ratio and writes ``<out>/firmware_frames.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, Port
from firmware_proto.codec import encode
from firmware_proto.enums import ConfigKey
from firmware_proto.header import Flags
from tilenet.agent import TileAgent
from tilenet.agent.ports import PortState
from tilenet.agent.receive import on_error, on_message
from tilenet.motor_driver import Calibration

ROOT = Path(__file__).resolve().parents[2]


def traffic(count: int) -> list[bytes]:
    """The frames both implementations handle, in order."""
    frames = [encode(m.Message(m.Enumerate(0, 0, 0, 4, 4), seq=1, src=HOST, dst=LOCAL))]
    ack = Flags.ACK_REQUESTED
    for i in range(count):
        seq = (i + 2) & 0xFFFF
        kind = i % 5
        if kind == 0:
            body: m.Body = m.Ping(i)
            msg = m.Message(body, seq=seq, src=HOST, dst=0x0000)
        elif kind == 1:
            msg = m.Message(m.GetState(), seq=seq, src=HOST, dst=0x0000)
        elif kind == 2:
            r = 85.0 + 10.0 * math.sin(i * 0.01)
            msg = m.Message(m.SetPose(0.0, 0.0, r), seq=seq, src=HOST, dst=0x0000, flags=ack)
        elif kind == 3:
            msg = m.Message(m.GetConfig(ConfigKey.VEL_MAX), seq=seq, src=HOST, dst=0x0000)
        else:
            msg = m.Message(m.Heartbeat(), seq=seq, src=HOST, dst=BROADCAST)
        frames.append(encode(msg))
    return frames


def run_c(frames: list[bytes]) -> dict[str, float]:
    subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "bench-tool"], check=True, cwd=ROOT)
    proc = subprocess.run(
        [str(ROOT / "out" / "firmware" / "bench_tool")],
        input="".join(f.hex() + "\n" for f in frames),
        capture_output=True,
        text=True,
        check=True,
    )
    fields = dict(kv.split("=") for kv in proc.stdout.split()[1:])
    return {k: float(v) for k, v in fields.items()}


class _NullLink:
    """A Link stand-in for the USB port: the agent only checks it is there."""


class HoldDriver:
    """Legs that stay where they are whatever they are told (no motor model cost).

    ``theta`` (rad) defaults to 1820 encoder counts on every leg, what the C tools read.
    """

    def __init__(self, theta: float = 1820 * 2 * math.pi / 16384) -> None:
        self._theta = np.full(3, theta)
        self.calibration = Calibration.identity()
        self.energised = True

    def command(self, theta: Any, velocity_ff: Any, now: float) -> None:
        return None

    def read_angles(self, now: float) -> Any:
        return self._theta

    def read_raw_angles(self, now: float) -> Any:
        return self._theta

    def energise(self, on: bool, now: float) -> None:
        self.energised = on

    def set_calibration(self, cal: Calibration) -> None:
        self.calibration = cal


class PythonTile:
    """One Python tile agent with only a USB port, driven without an event loop.

    :meth:`feed` hands it one wire frame at loop time ``now`` (s) through the agent's
    public receive path (``TileAgent.boot``, ``TileAgent.state`` / ``ctx``,
    :func:`tilenet.agent.receive.on_message` / :func:`~tilenet.agent.receive.on_error`,
    what the reader task does per decoded item) and returns the frames it queued.
    """

    def __init__(self) -> None:
        self.agent = TileAgent({Port.USB: _NullLink()}, HoldDriver())  # type: ignore[dict-item]
        self.agent.boot(0.0)
        self.usb: PortState = self.agent.state.ports[Port.USB]

    def feed(self, frame: bytes, now: float) -> list[bytes]:
        ctx, usb = self.agent.ctx, self.usb
        for item in usb.decoder.feed(frame):
            if isinstance(item, m.Message):
                on_message(ctx, item, usb, now)
            else:
                on_error(ctx, item, usb, now)
        out = list(usb.tx_queue)
        usb.tx_queue.clear()
        return out


def run_python(frames: list[bytes]) -> dict[str, float]:
    tile = PythonTile()
    replies = 0
    start = time.perf_counter()
    for i, frame in enumerate(frames):
        replies += len(tile.feed(frame, i * 1e-4))  # 100 µs per frame, as the C run
    seconds = time.perf_counter() - start
    return {
        "frames": len(frames),
        "seconds": seconds,
        "frames_per_s": len(frames) / seconds,
        "replies": replies,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20_000, help="frames after the Enumerate")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    args = parser.parse_args(argv)
    if args.frames < 1:
        print("frames_per_second: --frames must be ≥ 1", file=sys.stderr)
        return 2
    frames = traffic(args.frames)
    c = run_c(frames)
    py = run_python(frames)
    ratio = c["frames_per_s"] / py["frames_per_s"]
    print(f"C core       {c['frames_per_s']:>12,.0f} frames/s  ({c['replies']:.0f} replies)")
    print(f"Python agent {py['frames_per_s']:>12,.0f} frames/s  ({py['replies']:.0f} replies)")
    print(f"ratio C / Python: {ratio:.1f}×  (one run, {len(frames)} frames, same traffic)")
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"frames": len(frames), "c": c, "python": py, "ratio": ratio}
    (args.out / "firmware_frames.json").write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
