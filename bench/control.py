"""Coordinator timing: path planning and the controller step.

Usage: ``python bench/control.py [--out out/bench] [--sizes 2,8,32]``

For each square array size it measures every entry of :data:`TIMINGS` (median
per-call time over several repeats of a calibrated loop) and prints it with its
ratio to the baseline measured in the same run (``full_plan``: one fresh
single-pair Dijkstra). Results go to ``<out>/control.json``.

To add a timing (e.g. the controller step), append a :class:`Timing` whose
``setup`` takes the :class:`BenchArray` of one size and returns the zero-argument
callable to time; give it a ``budget_ms`` to have it checked against a target.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tilenet.control import CommandSet, Controller, ControllerConfig, apply_material_policy
from tilenet.geometry import ArrayGeometry
from tilenet.planning import RegionPlanner
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import TrackingState, TrackSample
from tilenet.transitions import TransitionPoseMap

BASELINE = "full_plan"


@dataclass
class BenchArray:
    """Everything a timing may need for one array size (built once, untimed)."""

    rows: int
    cols: int
    geometry: ArrayGeometry
    partition: RegionPartition
    planner: RegionPlanner
    poses: TransitionPoseMap
    pairs: list[tuple[RegionId, RegionId]]  # seeded (start, target) pairs
    far_pair: tuple[RegionId, RegionId]  # opposite corners: the longest path

    @classmethod
    def build(cls, rows: int, cols: int, seed: int = 0) -> BenchArray:
        geometry = ArrayGeometry(rows=rows, cols=cols)
        partition = RegionPartition(geometry)
        rng = random.Random(seed)
        ids = list(partition)
        pairs = [(rng.choice(ids), rng.choice(ids)) for _ in range(64)]
        return cls(
            rows=rows,
            cols=cols,
            geometry=geometry,
            partition=partition,
            planner=RegionPlanner(partition),
            poses=TransitionPoseMap(partition),
            pairs=pairs,
            far_pair=(RegionId.tile(0, 0), RegionId.tile(rows - 1, cols - 1)),
        )


@dataclass
class Timing:
    name: str
    description: str
    setup: Callable[[BenchArray], Callable[[], object]]
    budget_ms: dict[int, float] = field(default_factory=dict)  # array size → target, ms


def _cycle(items: list[tuple[RegionId, RegionId]]) -> Callable[[], tuple[RegionId, RegionId]]:
    i = 0

    def nxt() -> tuple[RegionId, RegionId]:
        nonlocal i
        i = (i + 1) % len(items)
        return items[i]

    return nxt


def _full_plan(a: BenchArray) -> Callable[[], object]:
    pick = _cycle(a.pairs)

    def run() -> object:
        return a.planner.plan_uncached(*pick())

    return run


def _full_plan_far(a: BenchArray) -> Callable[[], object]:
    return lambda: a.planner.plan_uncached(*a.far_pair)


def _tree_build(a: BenchArray) -> Callable[[], object]:
    pick = _cycle(a.pairs)

    def run() -> object:
        a.planner.clear_cache()
        return a.planner.tree(pick()[1])

    return run


def _cached_replan(a: BenchArray) -> Callable[[], object]:
    """Replan from a new region toward a cached target: the whole path."""
    target = a.far_pair[1]
    a.planner.tree(target)
    starts = [s for s, _ in a.pairs]
    i = 0

    def run() -> object:
        nonlocal i
        i = (i + 1) % len(starts)
        return a.planner.plan(starts[i], target)

    return run


def _cached_replan_far(a: BenchArray) -> Callable[[], object]:
    a.planner.tree(a.far_pair[1])
    return lambda: a.planner.plan(*a.far_pair)


def _next_region(a: BenchArray) -> Callable[[], object]:
    target = a.far_pair[1]
    a.planner.tree(target)
    return lambda: a.planner.next_region(a.far_pair[0], target)


def _transition_poses(a: BenchArray) -> Callable[[], object]:
    """Uncached pose set of one transition (cache bypassed to show the real cost)."""
    start = a.far_pair[0]
    nxt = a.partition.neighbours(start)[0]
    block = a.poses.block_for(start, nxt)
    return lambda: a.poses.poses_in_block(start, nxt, block)


def _controller(a: BenchArray, *, dwell_s: float = 0.5, centre: bool = False) -> Controller:
    target = a.partition.region(a.far_pair[1]).centre
    cfg = ControllerConfig(dwell_s=dwell_s, centre_on_tiles=centre)
    return Controller(a.partition, target, cfg, planner=RegionPlanner(a.partition))


def _stepper(ctl: Controller, points: list[tuple[float, float]]) -> Callable[[], object]:
    """Step ``ctl`` through ``points`` in turn, 20 ms apart (virtual time)."""
    state = {"t": 0.0, "i": 0}

    def run() -> object:
        t = state["t"] = state["t"] + 0.02
        i = state["i"] = (state["i"] + 1) % len(points)
        x, y = points[i]
        return ctl.step(t, TrackSample(t, x, y, 25.0), TrackingState.OK)

    return run


def _controller_step(a: BenchArray) -> Callable[[], object]:
    """A steady MOVING tick: dwell check, cached table poses (the common case)."""
    ctl = _controller(a)
    start = a.partition.region(a.far_pair[0]).centre
    run = _stepper(ctl, [start])
    for _ in range(40):  # past the dwell: MOVING toward the next region
        run()
    return run


def _controller_centring(a: BenchArray) -> Callable[[], object]:
    """A CENTRING tick: the PID and a fresh (rows, cols, 3) pose set."""
    ctl = _controller(a, centre=True)
    x, y = a.partition.region(a.far_pair[0]).centre
    run = _stepper(ctl, [(x + 40.0, y)])
    for _ in range(40):
        run()
    return run


def _controller_entry(a: BenchArray) -> Callable[[], object]:
    """Every tick a confirmed region entry (dwell 0): route update and pose set lookup."""
    ctl = _controller(a, dwell_s=0.0)
    first = a.far_pair[0]
    nxt = a.partition.neighbours(first)[0]
    pts = [a.partition.region(first).centre, a.partition.region(nxt).centre]
    return _stepper(ctl, pts)


def _material_check(a: BenchArray) -> Callable[[], object]:
    """The coordinator's per-send material check of a table pose set (with saturation)."""
    start = a.far_pair[0]
    nxt = a.partition.neighbours(start)[0]
    cmds = CommandSet.move(a.poses.poses(start, nxt).as_array(), saturate=True, label="bench")
    current = np.tile([0.0, 0.0, 90.0], (a.rows, a.cols, 1))
    return lambda: apply_material_policy(cmds, current, a.geometry, "saturate")


TIMINGS: list[Timing] = [
    Timing(BASELINE, "fresh single-pair Dijkstra, random pairs", _full_plan),
    Timing("full_plan_far", "fresh single-pair Dijkstra, corner to corner", _full_plan_far),
    Timing("tree_build", "shortest-path tree to a new target (reversed Dijkstra)", _tree_build),
    Timing(
        "cached_replan",
        "path from a random region to a cached target",
        _cached_replan,
        budget_ms={32: 1.0},
    ),
    Timing(
        "cached_replan_far",
        "path corner to corner from a cached tree (longest walk)",
        _cached_replan_far,
        budget_ms={32: 1.0},
    ),
    Timing("next_region", "next hop only, cached tree", _next_region),
    Timing("transition_poses", "pose set of one transition by symmetry", _transition_poses),
    Timing(
        "controller_step",
        "controller step, steady MOVING tick",
        _controller_step,
        budget_ms={32: 1.0},
    ),
    Timing(
        "controller_centre",
        "controller step, CENTRING tick (PID, new pose set)",
        _controller_centring,
        budget_ms={32: 1.0},
    ),
    Timing(
        "material_check",
        "coordinator material check of a table pose set (saturate policy)",
        _material_check,
    ),
    Timing(
        "controller_entry",
        "controller step with a region entry every tick (replan lookup)",
        _controller_entry,
        budget_ms={32: 1.0},
    ),
]


def measure(fn: Callable[[], object], *, repeats: int = 5, min_loop_s: float = 0.05) -> float:
    """Median per-call seconds over ``repeats`` loops, each at least ``min_loop_s`` long."""
    fn()  # warm-up: first-call effects are not what we measure
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_loop_s:
            break
        n *= 2 if dt <= 0 else max(2, min(10, int(min_loop_s / dt) + 1))
    samples = [dt / n]
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t0) / n)
    return statistics.median(samples)


def run(sizes: list[int], timings: list[Timing]) -> list[dict[str, Any]]:
    """One row per (array size, timing)."""
    results: list[dict[str, Any]] = []
    for n in sizes:
        arr = BenchArray.build(n, n)
        per: dict[str, float] = {t.name: measure(t.setup(arr)) for t in timings}
        base = per.get(BASELINE)
        for t in timings:
            ms = per[t.name] * 1e3
            budget = t.budget_ms.get(n)
            results.append(
                {
                    "array": f"{n}x{n}",
                    "regions": len(arr.partition),
                    "timing": t.name,
                    "description": t.description,
                    "ms": ms,
                    "ratio_to_full_plan": per[t.name] / base if base else None,
                    "budget_ms": budget,
                    "within_budget": None if budget is None else ms < budget,
                }
            )
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--sizes", default="2,8,32", help="comma-separated square array sizes")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    results = run(sizes, TIMINGS)
    report = {
        "bench": "control",
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "baseline": BASELINE,
        "results": results,
    }
    print(f"{'array':>6} {'regions':>7} {'timing':<18} {'ms':>10} {'× full':>8}  budget")
    for r in results:
        ratio = r["ratio_to_full_plan"]
        budget = (
            ""
            if r["budget_ms"] is None
            else (f"< {r['budget_ms']} ms: {'ok' if r['within_budget'] else 'MISSED'}")
        )
        print(
            f"{r['array']:>6} {r['regions']:>7} {r['timing']:<18} {r['ms']:>10.4f} "
            f"{ratio:>8.4f}  {budget}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "control.json"
    path.write_text(json.dumps(report, indent=2))
    print(f"wrote {path}")
    missed = [r for r in results if r["within_budget"] is False]
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
