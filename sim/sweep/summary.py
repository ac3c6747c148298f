"""A sweep's summary: one row per task and grid value, as a table and a figure.

A row groups the finished runs of one task under one combination of grid
values (seeds and starts pooled): runs, how many reached (every leg, or every
object), the median simulated time of those that did, the median wall time per
run, and how the others ended. The figure draws each row's success rate as a
bar (annotated k/n) beside its median time.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["SummaryRow", "summarise", "summary_figure", "summary_table"]


@dataclass(frozen=True)
class SummaryRow:
    """One task under one grid combination (``grid`` as ``key=value`` text)."""

    task: str
    label: str
    grid: str
    runs: int
    reached: int
    median_time_s: float | None
    median_wall_s: float
    failures: tuple[str, ...]

    @property
    def rate(self) -> float:
        return self.reached / self.runs if self.runs else 0.0


def _failure(result: Mapping[str, Any]) -> str:
    if "per_object" in result:
        bad = [o["phase"] for o in result["per_object"] if not o["reached"]]
        return f"{len(bad)} object(s) " + "/".join(sorted(set(bad)))
    phase = str(result.get("last_phase"))
    legs = int(result.get("legs", 1))
    return f"{phase} ({result.get('legs_reached', 0)}/{legs} legs)" if legs > 1 else phase


def summarise(records: Iterable[Mapping[str, Any]]) -> list[SummaryRow]:
    """Rows in the order their first run appears in ``records``."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    labels: dict[str, str] = {}
    for rec in records:
        params = rec["params"]
        grid = ", ".join(f"{k}={v}" for k, v in params.get("grid", {}).items())
        groups.setdefault((params["task"], grid), []).append(rec)
        labels[params["task"]] = params.get("label", params["task"])
    rows = []
    for (task, grid), recs in groups.items():
        results = [r["result"] for r in recs]
        ok = [r for r in results if r["reached"]]
        fails = [_failure(r) for r in results if not r["reached"]]
        rows.append(
            SummaryRow(
                task=task,
                label=labels[task],
                grid=grid,
                runs=len(results),
                reached=len(ok),
                median_time_s=statistics.median(r.get("makespan_s") or r["time_s"] for r in ok)
                if ok
                else None,
                median_wall_s=statistics.median(r["wall_s"] for r in results),
                failures=tuple(sorted(set(fails), key=fails.index)),
            )
        )
    return rows


def summary_table(rows: Sequence[SummaryRow]) -> str:
    """The rows as a Markdown table."""
    out = [
        "| task | grid | runs | reached | median time (s) | wall per run (s) | failures |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        med = "—" if r.median_time_s is None else f"{r.median_time_s:.1f}"
        how = ", ".join(r.failures) or "—"
        out.append(
            f"| {r.label} | {r.grid or '—'} | {r.runs} | {r.reached} | {med} "
            f"| {r.median_wall_s:.1f} | {how} |"
        )
    return "\n".join(out)


def summary_figure(rows: Sequence[SummaryRow], path: str | Path, *, title: str = "") -> Path | None:
    """Bars of the success rate per row (and the median time); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - depends on the environment
        return None
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    names = [f"{r.label}" + (f"\n{r.grid}" if r.grid else "") for r in rows]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 0.45 * len(rows) + 1.5), dpi=120, sharey=True)
    ys = range(len(rows))
    ax.barh(list(ys), [r.rate for r in rows], color="tab:green")
    for y, r in zip(ys, rows, strict=True):
        ax.text(min(r.rate, 0.85) + 0.02, y, f"{r.reached}/{r.runs}", va="center", fontsize=7)
    ax.set_xlim(0, 1.05)
    ax.set_xlabel("reached (fraction of runs)")
    ax.set_yticks(list(ys), names, fontsize=7)
    ax.invert_yaxis()
    bx.barh(list(ys), [r.median_time_s or 0.0 for r in rows], color="tab:blue")
    bx.set_xlabel("median simulated time of runs that reached (s)")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
