"""Parallel manipulation: K = 2, 4, 6 objects at once on 4×4 and 8×8, against sequential.

    python bench/parallel.py                 # every run of bench/parallel.toml (resumes)
    python bench/parallel.py --fresh         # start over
    python bench/parallel.py --only 4x4-k2   # one task

Every run is the whole closed loop with several objects (:mod:`sim.multi_loop`:
the fleet coordinator, real tile agents on the simulated bus, the 2.5D
physics with object–object contact, one ground-truth tracker per object), in
virtual time, run through the sweep engine (:mod:`sim.sweep`; ``--ray`` for a
Ray cluster). For each array and K the same objects run twice: ``parallel``
(cooperative routes, reserved tiles) and ``sequential`` (one object moves at a
time, the others keep their tiles neutral). Reported per run, from the run's
own record (:mod:`sim.multi_checks`): objects reached, makespan (first tick to
the last object reached), tiles that served two objects at once, object–object
contacts, the closest gap between two objects (mm, bounding circles), the
conflicts the plans resolved (objects that had to wait, reroute or yield),
moves refused then granted, deadlocks broken, and the wall time.

Writes ``--out``/``parallel.jsonl`` (the sweep's results), ``parallel.json``,
``parallel.md`` (the table) and ``parallel.png`` (makespan against K; the
paths of the largest 8×8 parallel run).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apps.sweep_cmd import fleet_paths_figure
from sim.sweep import EngineError, ResultStore, load_sweep, open_engine, run_sweep

SWEEP_FILE = Path(__file__).with_suffix(".toml")


def rows(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run, with the sequential makespan beside each parallel one."""
    out = []
    for rec in records:
        p, r = rec["params"], rec["result"]
        out.append(
            {
                "task": p["task"],
                "array": f"{p['array'][0]}×{p['array'][1]}",
                "k": r["objects"],
                "mode": p["fleet"]["mode"],
                "reached": r["objects_reached"],
                "makespan_s": r["makespan_s"],
                "time_s": r["time_s"],
                "served_overlaps": r["checks"]["served_overlaps"],
                "contacts": r["checks"]["contacts"],
                "min_gap_mm": r["checks"]["min_gap_mm"],
                "conflicts_resolved": r["outcome"]["conflicts_resolved"],
                "waits_resolved": r["outcome"]["waits_resolved"],
                "deadlocks": r["outcome"]["deadlocks"],
                "wall_s": r["wall_s"],
                "failures": [o["phase"] for o in r["per_object"] if not o["reached"]],
            }
        )
    seq = {(x["task"]): x["makespan_s"] for x in out if x["mode"] == "sequential"}
    for x in out:
        s = seq.get(x["task"])
        x["speedup"] = (
            s / x["makespan_s"]
            if x["mode"] == "parallel" and s and x["makespan_s"] and x["reached"] == x["k"]
            else None
        )
    return out


def table(rs: Sequence[dict[str, Any]]) -> str:
    lines = [
        "| array | K | mode | reached | makespan (s) | sequential / parallel | tiles serving two "
        "| contacts | closest gap (mm) | plan conflicts | waits | deadlocks | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for x in rs:
        mk = "—" if x["makespan_s"] is None else f"{x['makespan_s']:.1f}"
        sp = "" if x["speedup"] is None else f"{x['speedup']:.2f}×"
        gap = "—" if x["min_gap_mm"] is None else f"{x['min_gap_mm']:.0f}"
        fail = f" ({', '.join(x['failures'])})" if x["failures"] else ""
        lines.append(
            f"| {x['array']} | {x['k']} | {x['mode']} | {x['reached']}/{x['k']}{fail} | {mk} "
            f"| {sp} | {x['served_overlaps']} | {x['contacts']} | {gap} "
            f"| {x['conflicts_resolved']} | {x['waits_resolved']} | {x['deadlocks']} "
            f"| {x['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def figure(rs: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """Makespan against K, parallel and sequential, per array."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - depends on the environment
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4.2), dpi=130)
    for array, marker in (("4×4", "o"), ("8×8", "s")):
        for mode, style in (("parallel", "-"), ("sequential", "--")):
            pts = sorted(
                (x["k"], x["makespan_s"])
                for x in rs
                if x["array"] == array and x["mode"] == mode and x["makespan_s"] is not None
            )
            if pts:
                ax.plot(*zip(*pts, strict=True), style, marker=marker, label=f"{array} {mode}")
    ax.set_xlabel("objects K")
    ax.set_ylabel("makespan (simulated s)")
    ax.set_xticks([2, 4, 6])
    ax.legend(fontsize=8)
    ax.set_title("makespan: parallel against one at a time", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", default=None, metavar="auto|ADDRESS")
    ap.add_argument("--only", action="append", default=[])
    ap.add_argument("--fresh", action="store_true", help="forget finished runs")
    args = ap.parse_args(argv)
    sweep = load_sweep(SWEEP_FILE)
    jobs = sweep.jobs(only=args.only)
    store = ResultStore(args.out / "parallel.jsonl")
    if args.fresh:
        store.clear()
    try:
        engine = open_engine(args.ray, args.workers)
    except EngineError as exc:
        ap.error(str(exc))
    try:
        report = run_sweep(
            jobs,
            store,
            engine,
            on_record=lambda r: print(f"{r['status']:<5} {r['name']}", flush=True),
        )
    finally:
        engine.close()
    rs = rows(report.records)
    md = table(rs)
    png = figure(rs, args.out / "parallel.png")
    big = [r for r in report.records if r["params"]["fleet"]["mode"] == "parallel"]
    if big:
        rec = max(big, key=lambda r: (r["params"]["array"][0], r["result"]["objects"]))
        n = rec["params"]["array"][0]
        fleet_paths_figure(
            rec,
            args.out / "parallel_paths.png",
            f"{rec['result']['objects']} objects in parallel on {n}×{n}: "
            f"{rec['result']['objects_reached']} reached",
        )
    (args.out / "parallel.md").write_text(md + "\n")
    (args.out / "parallel.json").write_text(json.dumps({"runs": rs, **report.to_dict()}, indent=1))
    print(md)
    print(f"\n{report.ran} run(s) now, {report.skipped} reused; figure {png}")
    return 1 if report.errors else 0


if __name__ == "__main__":
    sys.exit(main())
