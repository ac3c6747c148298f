"""The sorting / distribution task on 8×8, against delivering the objects one at a time.

    python bench/sorting.py            # both runs of bench/sorting.toml (resumes)
    python bench/sorting.py --fresh

Objects of all four kinds (cube, puck, sphere, tetrahedron, twice each) are
due at the feed point TILE(3,0) every 8 s and are delivered to one bin per
kind; a delivered object leaves the array. ``parallel``: an object is fed as
soon as its time has come and the feed is clear, and every object on the array
moves at once (cooperative routes, reserved tiles); ``one at a time``: the next
object is fed only when the array is empty. Every run is the whole closed loop
in virtual time (:mod:`sim.multi_loop`), through the sweep engine.

Reported: delivered objects and the success rate; throughput in objects
delivered per simulated minute (over the run, first tick to the last object's
end); the time of the last delivery; the conflicts resolved — objects whose
plan had to wait, reroute or yield (summed over the plans), moves refused then
granted, deadlocks broken; from the record: tiles that served two objects at
once, object–object contacts and the closest gap between two objects (mm,
bounding circles). Writes ``--out``/``sorting.jsonl``, ``sorting.json``,
``sorting.md`` and ``sorting_paths.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim.sweep import EngineError, ResultStore, load_sweep, open_engine, run_sweep

SWEEP_FILE = Path(__file__).with_suffix(".toml")


def row(record: dict[str, Any]) -> dict[str, Any]:
    p, r = record["params"], record["result"]
    objs = r["per_object"]
    delivered = [o for o in objs if o["reached"]]
    ends = [o["finished_s"] for o in objs if o["finished_s"] is not None]
    span = r["time_s"]
    return {
        "mode": "one at a time" if p["one_at_a_time"] else "parallel",
        "objects": len(objs),
        "delivered": len(delivered),
        "success_rate": len(delivered) / len(objs) if objs else 0.0,
        "per_minute": 60.0 * len(delivered) / span if span > 0 else None,
        "last_delivery_s": max((o["finished_s"] for o in delivered), default=None),
        "last_end_s": max(ends, default=None),
        "time_s": span,
        "by_kind": {
            k: f"{sum(o['reached'] for o in objs if o['kind'] == k)}"
            f"/{sum(o['kind'] == k for o in objs)}"
            for k in ("cube", "puck", "sphere", "tetrahedron")
        },
        "failures": sorted({o["phase"] for o in objs if not o["reached"]}),
        "plan_conflicts": r["outcome"]["conflicts_resolved"],
        "waits_resolved": r["outcome"]["waits_resolved"],
        "deadlocks": r["outcome"]["deadlocks"],
        "served_overlaps": r["checks"]["served_overlaps"],
        "contacts": r["checks"]["contacts"],
        "min_gap_mm": r["checks"]["min_gap_mm"],
        "min_centre_mm": r["checks"]["min_centre_mm"],
        "wall_s": r["wall_s"],
    }


def table(rs: Sequence[dict[str, Any]]) -> str:
    lines = [
        "| mode | delivered | by kind (cube, puck, sphere, tetra) | objects / sim min "
        "| last delivery (s) | plan conflicts | waits | deadlocks | tiles serving two "
        "| contacts | closest gap (mm) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for x in rs:
        kinds = ", ".join(x["by_kind"].values())
        rate = "—" if x["per_minute"] is None else f"{x['per_minute']:.2f}"
        last = "—" if x["last_delivery_s"] is None else f"{x['last_delivery_s']:.0f}"
        gap = "—" if x["min_gap_mm"] is None else f"{x['min_gap_mm']:.0f}"
        fail = f" ({', '.join(x['failures'])})" if x["failures"] else ""
        lines.append(
            f"| {x['mode']} | {x['delivered']}/{x['objects']}{fail} | {kinds} | {rate} | {last} "
            f"| {x['plan_conflicts']} | {x['waits_resolved']} | {x['deadlocks']} "
            f"| {x['served_overlaps']} | {x['contacts']} | {gap} | {x['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def paths_figure(record: dict[str, Any], path: Path) -> Path | None:
    """The run's paths (:func:`apps.sweep_cmd.fleet_paths_figure`), titled with its deliveries."""
    from apps.sweep_cmd import fleet_paths_figure

    x = row(record)
    rows_, cols = record["params"]["array"]
    title = f"sorting on {rows_}×{cols}, {x['mode']}: {x['delivered']}/{x['objects']} delivered"
    return fleet_paths_figure(record, path, title)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", default=None, metavar="auto|ADDRESS")
    ap.add_argument("--fresh", action="store_true", help="forget finished runs")
    args = ap.parse_args(argv)
    jobs = load_sweep(SWEEP_FILE).jobs()
    store = ResultStore(args.out / "sorting.jsonl")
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
    rs = [row(r) for r in report.records]
    md = table(rs)
    for rec in report.records:
        suffix = "one_at_a_time" if rec["params"]["one_at_a_time"] else "parallel"
        paths_figure(rec, args.out / f"sorting_paths_{suffix}.png")
    (args.out / "sorting.md").write_text(md + "\n")
    (args.out / "sorting.json").write_text(json.dumps({"runs": rs, **report.to_dict()}, indent=1))
    print(md)
    return 1 if report.errors else 0


if __name__ == "__main__":
    sys.exit(main())
