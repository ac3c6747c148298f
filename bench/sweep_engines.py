"""The sweep engines measured: local process pool against Ray, scaling, and a restart.

    python bench/sweep_engines.py scaling            # the first 24 runs on 1, then 2 workers
    python bench/sweep_engines.py local               # all 210 runs, stopped once and restarted
    python bench/sweep_engines.py ray --address ADDR  # the first 40 runs on a Ray cluster
    python bench/sweep_engines.py report              # the table from what the steps wrote

Every step drives the user's command, ``tilenet sweep bench/sweep.toml``
(:mod:`apps.sweep_cmd`), as a subprocess with its own ``--out`` folder under
``--out`` (default ``out/bench/sweep``), and reads back what it wrote: the
report it prints with ``--json`` (runs now, skipped, wall time, runs per hour,
engine, workers) and its results file (one JSON line per run). The runs are the
210 one-hop point-to-point runs of ``bench/sweep.toml`` (2×2, three objects ×
five starts × seven seeds × both φ readings), each a whole closed loop in
virtual time.

* ``scaling``: the same first 24 runs, fresh, with ``--workers 1`` and then
  ``--workers 2``; runs per hour of each and their ratio.
* ``local``: every run with ``--workers 2``; the first invocation is
  interrupted (SIGTERM, handled as Ctrl-C) once ``--stop-after`` runs are in the results
  file, the second (the same command) must report those as skipped and run the
  rest. Runs per hour over both invocations.
* ``ray``: the first 40 runs with ``--ray ADDRESS`` (start the cluster first:
  ``ray start --head --num-cpus 2``; ``ray stop`` after); then, run by run,
  the Ray outcome against the local one (everything but wall time and worker).
* ``report``: ``sweep_engines.json`` and ``sweep_engines.md`` from the above.

The machine is shared: the load average (1 min) is recorded at the start and
end of every step; runs per hour are only comparable at similar load.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SWEEP = Path(__file__).with_name("sweep.toml")
NAME = "hops"  # [sweep] name in sweep.toml: the results file is NAME.jsonl
#: Result fields that depend on where and when a run ran, not on what it did.
VOLATILE = ("wall_s",)


def _load() -> float:
    return os.getloadavg()[0]


def _sweep(out: Path, *extra: str) -> dict[str, Any]:
    """``tilenet sweep bench/sweep.toml --out OUT --json EXTRA…``: its JSON report."""
    cmd = [sys.executable, "-m", "apps.cli", "sweep", str(SWEEP), "--out", str(out), "--json"]
    done = subprocess.run([*cmd, *extra], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"sweep failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    report: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    report["stderr"] = done.stderr.strip()
    return report


def _results(out: Path) -> dict[str, dict[str, Any]]:
    """The ok records of the results file in ``out``, by key."""
    path = out / f"{NAME}.jsonl"
    recs: dict[str, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if rec.get("status") == "ok":
                recs[rec["key"]] = rec
    return recs


def _fresh(out: Path) -> None:
    (out / f"{NAME}.jsonl").unlink(missing_ok=True)


def scaling(root: Path, runs: int) -> dict[str, Any]:
    step: dict[str, Any] = {"runs": runs, "load_start": _load()}
    for workers in (1, 2):
        out = root / f"scaling_w{workers}"
        _fresh(out)
        rep = _sweep(out, "--limit", str(runs), "--workers", str(workers))
        step[f"w{workers}"] = {k: rep[k] for k in ("ran", "wall_s", "runs_per_hour", "workers")}
        step[f"load_after_w{workers}"] = _load()
    r1, r2 = step["w1"]["runs_per_hour"], step["w2"]["runs_per_hour"]
    step["speedup_2_over_1"] = r2 / r1 if r1 else None
    return step


def local(root: Path, stop_after: int, runs: int | None) -> dict[str, Any]:
    """Every run (or the first ``runs``) on 2 workers, interrupted once after
    ``stop_after`` results, then resumed."""
    out = root / "local"
    _fresh(out)
    step: dict[str, Any] = {"load_start": _load()}
    cmd = [sys.executable, "-m", "apps.cli", "sweep", str(SWEEP), "--out", str(out)]
    if runs is not None:
        cmd += ["--limit", str(runs)]
    t0 = time.perf_counter()
    first = subprocess.Popen(
        [*cmd, "--workers", "2", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    while first.poll() is None and len(_results(out)) < stop_after:
        time.sleep(0.5)
    # SIGTERM, handled as Ctrl-C (the runs in flight finish, the rest wait); not SIGINT,
    # which a background job of a non-interactive shell inherits as ignored.
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate()
    step["first"] = {
        "exit": first.returncode,
        "wall_s": time.perf_counter() - t0,
        "finished": len(_results(out)),
        "stderr": err.strip().splitlines()[-1:] if err.strip() else [],
    }
    second = _sweep(out, "--workers", "2", *(["--limit", str(runs)] if runs else []))
    step["second"] = {
        k: second[k] for k in ("total", "skipped", "ran", "errors", "wall_s", "runs_per_hour")
    }
    step["second"]["skipped_line"] = next(
        (ln for ln in second["stderr"].splitlines() if "skipped" in ln), None
    )
    ran = step["first"]["finished"] + second["ran"]
    wall = step["first"]["wall_s"] + second["wall_s"]
    step["runs"] = len(_results(out))
    step["runs_per_hour"] = 3600.0 * ran / wall
    step["load_end"] = _load()
    return step


def ray(root: Path, address: str, runs: int) -> dict[str, Any]:
    out = root / "ray"
    _fresh(out)
    step: dict[str, Any] = {"address": address, "load_start": _load()}
    rep = _sweep(out, "--ray", address, "--limit", str(runs))
    step["report"] = {
        k: rep[k] for k in ("ran", "errors", "wall_s", "runs_per_hour", "engine", "workers")
    }
    step["load_end"] = _load()
    step["comparison"] = compare(_results(out), _results(root / "local"))
    return step


def _stable(result: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in result.items() if k not in VOLATILE}


def compare(ray_recs: dict[str, dict[str, Any]], local_recs: dict[str, dict[str, Any]]) -> Any:
    """Run by run, whether the Ray outcome equals the local one (all but wall time)."""
    same, differ, missing = [], [], []
    for key, rec in sorted(ray_recs.items()):
        other = local_recs.get(key)
        if other is None:
            missing.append(key)
        elif _stable(rec["result"]) == _stable(other["result"]):
            same.append(key)
        else:
            differ.append(key)
    workers = sorted({r["worker"] for r in ray_recs.values()})
    return {
        "compared": len(same) + len(differ),
        "identical": len(same),
        "different": differ,
        "missing_locally": missing,
        "ray_workers": workers,
    }


def report(root: Path) -> str:
    data = {p.stem: json.loads(p.read_text()) for p in sorted(root.glob("step_*.json"))}
    (root / "sweep_engines.json").write_text(json.dumps(data, indent=1))
    lines = [
        "| step | runs | wall (s) | runs/hour | load avg (1 min) | notes |",
        "|---|---|---|---|---|---|",
    ]
    sc = data.get("step_scaling")
    if sc:
        for w in (1, 2):
            x = sc[f"w{w}"]
            note = f"{sc['speedup_2_over_1']:.2f}× the 1-worker rate" if w == 2 else ""
            lines.append(
                f"| local pool, {w} worker(s) | {x['ran']} | {x['wall_s']:.0f} "
                f"| {x['runs_per_hour']:.0f} | {sc['load_start']:.1f}–{sc[f'load_after_w{w}']:.1f} "
                f"| {note} |"
            )
    lo = data.get("step_local")
    if lo:
        s = lo["second"]
        lines.append(
            f"| local pool, 2 workers, all | {lo['runs']} | "
            f"{lo['first']['wall_s'] + s['wall_s']:.0f} | {lo['runs_per_hour']:.0f} "
            f"| {lo['load_start']:.1f}–{lo['load_end']:.1f} | stopped by SIGTERM after "
            f"{lo['first']['finished']} runs (exit {lo['first']['exit']}); restart skipped "
            f"{s['skipped']}, ran {s['ran']} |"
        )
    ry = data.get("step_ray")
    if ry:
        r, c = ry["report"], ry["comparison"]
        lines.append(
            f"| Ray ({ry['address']}), {r['workers']} workers | {r['ran']} | {r['wall_s']:.0f} "
            f"| {r['runs_per_hour']:.0f} | {ry['load_start']:.1f}–{ry['load_end']:.1f} "
            f"| {c['identical']}/{c['compared']} outcomes identical to the local pool's |"
        )
    md = "\n".join(lines)
    (root / "sweep_engines.md").write_text(md + "\n")
    return md


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("step", choices=("scaling", "local", "ray", "report"))
    ap.add_argument("--out", type=Path, default=Path("out/bench/sweep"))
    ap.add_argument("--address", default="auto", help="the Ray cluster (ray step)")
    ap.add_argument("--runs", type=int, default=None, help="runs (scaling 24, local 210, ray 40)")
    ap.add_argument("--stop-after", type=int, default=40, help="local: interrupt after N runs")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.step == "scaling":
        data = scaling(args.out, args.runs or 24)
    elif args.step == "local":
        data = local(args.out, args.stop_after, args.runs)
    elif args.step == "ray":
        data = ray(args.out, args.address, args.runs or 40)
    else:
        print(report(args.out))
        return 0
    (args.out / f"step_{args.step}.json").write_text(json.dumps(data, indent=1))
    print(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
