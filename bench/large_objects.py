"""Benchmark: a 32×32 virtual array moving 4 objects with the 2.5D surface physics.

Usage: ``python bench/large_objects.py [--out out/bench] [--size 32] [--seconds 10]``

Not the coordinator's closed loop — ``sim.closed_loop`` runs one object on
main — but its parts: the virtual array (default configuration), the
:class:`sim.physics.Surface25D` physics fed the legs' true poses by a
:class:`sim.surface_loop.SurfaceLoop` (100 Hz), 4 spheres, one per quadrant,
and a host (``ArrayClient`` over the USB link) that every 0.5 s tilts the 3×3
tiles under each object's current position towards +x then −x (SetPose, φ
0.12 rad, acknowledged), so every object rolls back and forth and the tiles
under it move. Reports simulated s per wall s and per CPU s of the moving
window, ticks run, frames received per tile per second, and each object's
path length (mm: proof that they moved). Writes ``<out>/large_objects.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from firmware_proto.session import HostSession
from sim.physics.backends import make_physics
from sim.surface_loop import SurfaceLoop
from sim.virtual_array import VirtualArray, run_virtual
from tilenet.host import DEFAULT_RETRY, ArrayClient

TILT = 0.12  # rad
RADIUS_MM = 85.0


def _tile_under(va: VirtualArray, x: float, y: float) -> tuple[int, int]:
    g = va.geometry
    col = round(x / g.spacing + (va.cols - 1) / 2)
    row = round((va.rows - 1) / 2 - y / g.spacing)
    return min(max(row, 1), va.rows - 2), min(max(col, 1), va.cols - 2)


def run(n: int, seconds: float) -> dict[str, Any]:
    out: dict[str, Any] = {"n": n}

    async def main() -> None:
        loop = asyncio.get_running_loop()
        va = VirtualArray(n, n)
        out["chatter"] = va.config.agent.chatter
        physics = make_physics("25d", va.geometry, seed=1)
        quarter = n // 4
        starts = [(quarter, quarter), (quarter, 3 * quarter), (3 * quarter, quarter),
                  (3 * quarter, 3 * quarter)]  # fmt: skip
        ids = []
        for i, (r, c) in enumerate(starts):
            x, y = va.geometry.tile_centre(r, c)
            physics.place_object("sphere", x, y, object_id=i)
            ids.append(i)
        surface = SurfaceLoop(physics, lambda: va.poses(measured=False))
        paths = [0.0] * len(ids)
        async with (
            va,
            HostSession(va.host, retry=DEFAULT_RETRY) as session,
            asyncio.TaskGroup() as tg,
        ):
            client = ArrayClient(session)
            await client.enumerate(settle_s=1.0 + 0.02 * n)
            runner = tg.create_task(surface.run())
            await asyncio.sleep(0.5)
            last = [physics.object_state(i).position for i in ids]
            rx0 = sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values())
            ticks0 = sum(a.counters.ticks for _, a in va.tiles())
            w0, c0, t0 = time.perf_counter(), time.process_time(), loop.time()
            step = 0
            while loop.time() - t0 < seconds:
                delta = 0.0 if step % 2 == 0 else math.pi  # towards +x, then −x
                for i in ids:
                    x, y, _ = physics.object_state(i).position
                    r0, c0_ = _tile_under(va, float(x), float(y))
                    for r in range(r0 - 1, r0 + 2):
                        for c in range(c0_ - 1, c0_ + 2):
                            await client.set_pose((r, c), (delta, TILT, RADIUS_MM), saturate=True)
                step += 1
                end = loop.time() + 0.5
                while loop.time() < end:
                    await asyncio.sleep(0.05)
                    for i in ids:
                        pos = physics.object_state(i).position
                        paths[i] += math.dist(pos[:2], last[i][:2])
                        last[i] = pos
            wall, cpu, sim = time.perf_counter() - w0, time.process_time() - c0, loop.time() - t0
            rx = sum(ps.rx_frames for _, a in va.tiles() for ps in a.state.ports.values()) - rx0
            ticks = sum(a.counters.ticks for _, a in va.tiles()) - ticks0
            runner.cancel()
        out.update(
            simulated_s=sim,
            sim_s_per_wall_s=sim / wall,
            sim_s_per_cpu_s=sim / cpu,
            frames_per_tile_per_s=rx / (n * n) / sim,
            ticks_run_fraction=ticks / (n * n * sim * va.config.agent.setpoint_rate_hz),
            object_path_mm=paths,
            on_array=[bool(physics.object_state(i).on_array) for i in ids],
        )

    run_virtual(main)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    parser.add_argument("--size", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args(argv)
    if not 8 <= args.size <= 64 or not args.seconds > 0:
        parser.error("size must be 8..64 and seconds > 0")
    load = os.getloadavg()
    result = run(args.size, args.seconds)
    result["load_average_before"] = load
    result["load_average_after"] = os.getloadavg()
    print(json.dumps(result, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "large_objects.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
