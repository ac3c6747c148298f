"""Sweeps: grids of closed-loop runs on a local process pool or a Ray cluster.

Modules: ``spec`` (the sweep file and its runs: :func:`load_sweep`,
:class:`Job`), ``runner`` (one run from its parameters: :func:`run_job`),
``store`` (the results file, one JSON line per run, resumable:
:class:`ResultStore`), ``engines`` (:class:`LocalPool`, :class:`RayEngine`:
existing distributed engines, never a home-made one), ``sweep``
(:func:`run_sweep`), ``summary`` (the table and figure). The command is
``tilenet sweep`` (:mod:`apps.sweep_cmd`).
"""

from sim.sweep.engines import Engine, EngineError, LocalPool, RayEngine, open_engine
from sim.sweep.spec import Job, Sweep, SweepTask, load_sweep
from sim.sweep.store import ResultStore
from sim.sweep.summary import SummaryRow, summarise, summary_figure, summary_table
from sim.sweep.sweep import SweepReport, run_sweep

__all__ = [
    "Engine",
    "EngineError",
    "Job",
    "LocalPool",
    "RayEngine",
    "ResultStore",
    "SummaryRow",
    "Sweep",
    "SweepReport",
    "SweepTask",
    "load_sweep",
    "open_engine",
    "run_sweep",
    "summarise",
    "summary_figure",
    "summary_table",
]
