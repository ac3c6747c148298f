"""Running a sweep: skip what is done, run the rest on an engine, record each run.

:func:`run_sweep` reads the results file (:class:`~sim.sweep.store.ResultStore`),
sets aside the jobs already finished (``skipped``), hands the others to the
engine and appends one record per run as it finishes — so a sweep stopped at
any point (Ctrl-C, a killed machine) is started again with the same command
and runs only what is missing. ``progress`` (optional) wraps the stream of
finished runs (a progress bar on a terminal, :mod:`apps.progress`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from sim.sweep.engines import Engine, Outcome
from sim.sweep.spec import Job
from sim.sweep.store import ResultStore

__all__ = ["Progress", "SweepReport", "run_sweep"]

T = TypeVar("T")
#: ``progress(iterable, total, label)`` yields the iterable's items, showing progress.
Progress = Callable[[Iterable[Any], int, str], Iterator[Any]]


@dataclass
class SweepReport:
    """What one invocation did: ``total`` jobs, ``skipped`` (already finished),
    ``ran`` now, of which ``errors``; ``wall_s`` for the runs made now; the
    ``engine`` and its ``workers``; ``records`` of every job finished (now or
    before), in job order."""

    total: int
    skipped: int
    ran: int
    errors: int
    wall_s: float
    engine: str
    workers: int
    records: list[dict[str, Any]] = field(default_factory=list)

    @property
    def runs_per_hour(self) -> float | None:
        return None if self.ran == 0 or self.wall_s <= 0 else self.ran * 3600.0 / self.wall_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "total": self.total,
            "skipped": self.skipped,
            "ran": self.ran,
            "errors": self.errors,
            "wall_s": self.wall_s,
            "runs_per_hour": self.runs_per_hour,
            "engine": self.engine,
            "workers": self.workers,
        }


def run_sweep(
    jobs: Sequence[Job],
    store: ResultStore,
    engine: Engine,
    *,
    progress: Progress | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> SweepReport:
    """Run every job of ``jobs`` not yet finished in ``store`` on ``engine``."""
    done = store.finished()
    todo = [j for j in jobs if j.key not in done]
    skipped = len(jobs) - len(todo)
    errors = 0
    t0 = time.perf_counter()  # wall time is a figure here, it drives nothing
    stream: Iterable[tuple[Job, Outcome]] = engine.run(todo)
    if progress is not None:
        stream = progress(stream, len(todo), f"{engine.name} ×{engine.workers}")
    for job, (status, value, worker) in stream:
        record: dict[str, Any] = {
            "key": job.key,
            "name": job.name,
            "status": status,
            "engine": engine.name,
            "worker": worker,
            "params": dict(job.params),
        }
        record["result" if status == "ok" else "error"] = value
        errors += status != "ok"
        store.append(record)
        if on_record is not None:
            on_record(record)
    wall = time.perf_counter() - t0
    finished = store.finished()
    return SweepReport(
        total=len(jobs),
        skipped=skipped,
        ran=len(todo),
        errors=errors,
        wall_s=wall,
        engine=engine.name,
        workers=engine.workers,
        records=[finished[j.key] for j in jobs if j.key in finished],
    )
