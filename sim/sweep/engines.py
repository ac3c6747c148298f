"""Where a sweep's runs execute: a local process pool, or a Ray cluster.

Both are existing engines driven the same way: :meth:`Engine.run` takes the
jobs and yields ``(job, outcome)`` as each run finishes, whatever the order;
``outcome`` is ``("ok", summary)`` or ``("error", "Type: message")`` (a run
that raised is reported, never lost). ``workers`` bounds the runs in flight.

* :class:`LocalPool` — :class:`concurrent.futures.ProcessPoolExecutor`, one
  process per worker (default: the machine's CPUs).
* :class:`RayEngine` — ``ray.init(address=...)``: ``"auto"`` joins the cluster
  this machine belongs to (``ray start --head``), or give its address
  (``127.0.0.1:6379``, ``ray://host:10001``); each run is a Ray task of one CPU.
  Ray is the optional extra ``tilenet[ray]``; without it :class:`EngineError`
  says so. The workers import this package, so every node needs tilenet
  installed (on one machine the cluster uses this environment).
"""

from __future__ import annotations

import importlib
import os
import socket
import traceback
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

from sim.sweep.spec import Job

__all__ = [
    "Engine",
    "EngineError",
    "LocalPool",
    "Outcome",
    "RayEngine",
    "open_engine",
    "run_safely",
]

#: ``("ok", summary)`` or ``("error", "Type: message")``, with the worker's name.
Outcome = tuple[str, Any, str]


class EngineError(RuntimeError):
    """An engine that cannot be used here (Ray missing, no cluster at the address)."""


def run_safely(params: Mapping[str, Any]) -> Outcome:
    """:func:`~sim.sweep.runner.run_job` in a worker: its summary, or the error."""
    from sim.sweep.runner import run_job

    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        return ("ok", run_job(params), worker)
    except Exception as exc:
        last = traceback.extract_tb(exc.__traceback__)[-1:]
        where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
        return ("error", f"{type(exc).__name__}: {exc}{where}", worker)


class Engine(Protocol):
    """What a sweep needs from an engine."""

    name: str
    workers: int

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Outcome]]: ...

    def close(self) -> None: ...


class LocalPool:
    """Runs on ``workers`` local processes (default: every CPU)."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool: ProcessPoolExecutor | None = None

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Outcome]]:
        self._pool = pool = ProcessPoolExecutor(max_workers=self.workers)
        pending: dict[Future[Outcome], Job] = {}
        todo = list(jobs)
        try:
            while todo or pending:
                while todo and len(pending) < 2 * self.workers:
                    job = todo.pop(0)
                    pending[pool.submit(run_safely, dict(job.params))] = job
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield pending.pop(fut), fut.result()
        finally:
            self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayEngine:
    """Runs as Ray tasks on the cluster at ``address`` (``"auto"``: this machine's)."""

    name = "ray"

    def __init__(self, address: str, workers: int | None = None) -> None:
        try:
            ray = importlib.import_module("ray")
        except ImportError:
            raise EngineError("Ray is not installed: pip install 'tilenet[ray]'") from None
        self._ray: Any = ray
        # A program that has connected already (a test's local cluster) keeps its connection.
        self._owns = not ray.is_initialized()
        try:
            if self._owns:
                ray.init(address=address, log_to_driver=False, logging_level="ERROR")
        except (ConnectionError, RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise EngineError(f"no Ray cluster at {address!r}: {first}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, workers or cpus)
        self.address = address
        self._task = ray.remote(num_cpus=1)(run_safely)

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Outcome]]:
        ray = self._ray
        pending: dict[Any, Job] = {}
        todo = list(jobs)
        try:
            while todo or pending:
                while todo and len(pending) < self.workers:
                    job = todo.pop(0)
                    pending[self._task.remote(dict(job.params))] = job
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    yield pending.pop(ref), ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns:
            self._ray.shutdown()


def open_engine(ray: str | None, workers: int | None = None) -> Engine:
    """The engine a command names: a :class:`RayEngine` on the cluster at ``ray``
    (``"auto"`` or an address), else a :class:`LocalPool`, of ``workers`` workers.
    Raises :class:`EngineError` when Ray cannot be used."""
    return RayEngine(ray, workers) if ray else LocalPool(workers)
