"""Running cases: one case with its time bound and clean-up, or the whole suite.

Both entry points use :func:`run_case`: the pytest plugin (one pytest item per
case, through :class:`SuiteDriver`) and ``tilenet conformance`` (through
:func:`run_suite_sync`). Neither needs pytest at run time.

Which clock
-----------
A ``sim://`` endpoint runs in **virtual time** by default: the runner makes a
``looptime`` event loop, so the simulated array's seconds pass as fast as the
CPU allows and the suite's time bounds are judged in simulated seconds.
``sim://…?realtime=1`` (the option is consumed here, not passed to the link
registry) and every other URL — a device path, a pty, ``socket://`` — run on a
plain asyncio loop in real time, as hardware must.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import fnmatch
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from firmware_proto.conformance.case import CASES, Case, CaseFailed, CaseSkipped
from firmware_proto.conformance.endpoint import (
    Endpoint,
    EndpointSetupError,
    SuiteOptions,
    open_endpoint,
)
from firmware_proto.session import SessionError

__all__ = [
    "CaseResult",
    "Outcome",
    "SuiteDriver",
    "SuiteResult",
    "all_cases",
    "new_event_loop",
    "run_case",
    "run_suite",
    "run_suite_sync",
    "select_cases",
]

#: Time bound of the clean-up after each case, s (loop time).
RESTORE_BUDGET_S = 30.0


class Outcome(enum.Enum):
    PASSED = "pass"
    FAILED = "fail"
    SKIPPED = "skip"
    #: The case could not be judged (endpoint setup or clean-up failed, a bug in the case).
    ERROR = "error"


@dataclass(frozen=True)
class CaseResult:
    """What one case gave: outcome, a one-line message, duration in loop seconds."""

    case: Case
    outcome: Outcome
    message: str = ""
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.outcome in (Outcome.PASSED, Outcome.SKIPPED)

    def line(self) -> str:
        """``PASS  §3  framing.bad_crc  a frame with a bad CRC is ignored …  (0.31 s)``."""
        text = f"{self.outcome.value.upper():5} {self.case.clause:5} {self.case.id:28} "
        text += f"{self.case.title} ({self.duration_s:.2f} s)"
        if self.message and self.outcome is not Outcome.PASSED:
            text += f"\n      {self.message}"
        return text


@dataclass
class SuiteResult:
    """Results in run order, plus the URL and the endpoint's shape (rows, cols)."""

    url: str
    results: list[CaseResult] = field(default_factory=list)
    shape: tuple[int, int] | None = None
    virtual_time: bool = False
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    def counts(self) -> dict[Outcome, int]:
        out = dict.fromkeys(Outcome, 0)
        for r in self.results:
            out[r.outcome] += 1
        return out


def all_cases() -> list[Case]:
    """Every case, in run order (imports the case modules on first use)."""
    import firmware_proto.conformance.cases  # noqa: F401  (registers)

    return list(CASES)


def select_cases(patterns: Sequence[str] = ()) -> list[Case]:
    """Cases whose id matches any of ``patterns`` (fnmatch, or a plain substring)."""
    cases = all_cases()
    if not patterns:
        return cases
    return [c for c in cases if any(fnmatch.fnmatch(c.id, p) or p in c.id for p in patterns)]


async def run_case(endpoint: Endpoint, case: Case) -> CaseResult:
    """Run ``case`` within its time bound, then restore the endpoint. Never raises
    except CancelledError."""
    loop = asyncio.get_running_loop()
    started = loop.time()
    if case.multi_tile and not endpoint.topology.is_multi_tile:
        return CaseResult(case, Outcome.SKIPPED, "single-tile endpoint", 0.0)
    budget = case.budget_s * endpoint.options.time_scale
    outcome, message = Outcome.PASSED, ""
    try:
        async with asyncio.timeout(budget):
            await case(endpoint)
    except CaseSkipped as exc:
        outcome, message = Outcome.SKIPPED, exc.reason
    except CaseFailed as exc:
        outcome, message = Outcome.FAILED, str(exc)
    except TimeoutError:
        outcome, message = Outcome.FAILED, f"{case.clause}: exceeded the time bound of {budget:g} s"
    except SessionError as exc:
        # A missing, refused or wrong reply to a well-formed request: the endpoint's fault.
        outcome, message = Outcome.FAILED, f"{case.clause}: {type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug in a case must not stop the suite
        outcome, message = Outcome.ERROR, f"{type(exc).__name__}: {exc}"
    try:
        async with asyncio.timeout(RESTORE_BUDGET_S * endpoint.options.time_scale):
            await endpoint.restore()
    except Exception as exc:
        note = f"clean-up failed: {type(exc).__name__}: {exc}"
        if outcome is Outcome.PASSED:
            outcome, message = Outcome.ERROR, note
        else:
            message = f"{message}; {note}"
    return CaseResult(case, outcome, message, loop.time() - started)


async def run_suite(
    options: SuiteOptions,
    cases: Iterable[Case] | None = None,
    *,
    on_result: Callable[[CaseResult], None] | None = None,
) -> SuiteResult:
    """Open the endpoint and run ``cases`` (default: all) in order."""
    chosen = list(all_cases() if cases is None else cases)
    loop = asyncio.get_running_loop()
    started = loop.time()
    suite = SuiteResult(options.url)
    try:
        async with open_endpoint(options) as endpoint:
            suite.shape = endpoint.topology.shape
            for case in chosen:
                result = await run_case(endpoint, case)
                suite.results.append(result)
                if on_result is not None:
                    on_result(result)
    except EndpointSetupError as exc:
        done = {r.case.id for r in suite.results}
        for case in chosen:
            if case.id not in done:
                result = CaseResult(case, Outcome.ERROR, f"endpoint: {exc}")
                suite.results.append(result)
                if on_result is not None:
                    on_result(result)
    suite.duration_s = loop.time() - started
    return suite


def new_event_loop(options: SuiteOptions) -> asyncio.AbstractEventLoop:
    """A looptime (virtual time) loop for ``sim://`` endpoints, else a plain one."""
    if not options.realtime:
        try:
            import looptime
        except ImportError:  # pragma: no cover - looptime is a declared dependency
            return asyncio.new_event_loop()
        # One idle loop cycle per clock jump (looptime's default is 42): nothing
        # outside the loop feeds a sim:// endpoint, and the suite runs ~2× faster.
        loop: asyncio.AbstractEventLoop = looptime.new_event_loop(start=0, noop_cycles=1)
        return loop
    return asyncio.new_event_loop()


def run_suite_sync(
    options: SuiteOptions,
    cases: Iterable[Case] | None = None,
    *,
    on_result: Callable[[CaseResult], None] | None = None,
) -> SuiteResult:
    """:func:`run_suite` on a loop of its own, chosen by :func:`new_event_loop`.

    Run by :class:`asyncio.Runner`, as ``asyncio.run`` runs a program: Ctrl-C
    cancels the suite's task (it unwinds, and its endpoint closes its link) and
    then raises KeyboardInterrupt here. Never a KeyboardInterrupt raised at an
    arbitrary point of the loop — inside a transport's write it broke the link
    and failed every case left.
    """
    with asyncio.Runner(loop_factory=lambda: new_event_loop(options)) as runner:
        suite = runner.run(run_suite(options, cases, on_result=on_result))
    suite.virtual_time = not options.realtime
    return suite


class SuiteDriver:
    """Runs cases one at a time for a synchronous caller (one pytest item per case).

    The endpoint stays open between cases: one long-lived task on the driver's
    own loop owns it (its root task, as ``asyncio.run``'s main task would be) and
    takes cases from a queue; :meth:`run` runs the loop until that case's result
    is ready. :meth:`close` cancels the task and closes the loop.
    """

    def __init__(self, options: SuiteOptions) -> None:
        self.options = options
        self.loop = new_event_loop(options)
        self._queue: asyncio.Queue[tuple[Case, asyncio.Future[CaseResult]]] | None = None
        self._task: asyncio.Task[None] | None = None
        self._setup_error: BaseException | None = None
        self.shape: tuple[int, int] | None = None

    async def _serve(self, ready: asyncio.Future[None]) -> None:
        queue: asyncio.Queue[tuple[Case, asyncio.Future[CaseResult]]] = asyncio.Queue()
        self._queue = queue
        try:
            async with open_endpoint(self.options) as endpoint:
                self.shape = endpoint.topology.shape
                ready.set_result(None)
                while True:
                    case, future = await queue.get()
                    future.set_result(await run_case(endpoint, case))
        except EndpointSetupError as exc:
            self._setup_error = exc
        finally:
            if not ready.done():
                ready.set_result(None)

    async def _submit(self, case: Case) -> CaseResult:
        if self._task is None:
            ready: asyncio.Future[None] = self.loop.create_future()
            self._task = self.loop.create_task(self._serve(ready), name="conformance endpoint")
            await ready
        if self._setup_error is not None:
            return CaseResult(case, Outcome.ERROR, f"endpoint: {self._setup_error}")
        if self._task.done():
            return CaseResult(case, Outcome.ERROR, "endpoint task ended")
        assert self._queue is not None
        future: asyncio.Future[CaseResult] = self.loop.create_future()
        await self._queue.put((case, future))
        waiters: set[asyncio.Future[Any]] = {future, self._task}
        await asyncio.wait(waiters, return_when=asyncio.FIRST_COMPLETED)
        if future.done():
            return future.result()
        error = self._task.exception() if not self._task.cancelled() else None
        return CaseResult(case, Outcome.ERROR, f"endpoint task failed: {error!r}")

    def run(self, case: Case) -> CaseResult:
        """Run one case to completion (blocking) and return its result."""
        return self.loop.run_until_complete(self._submit(case))

    def close(self) -> None:
        """Stop the endpoint task, close the link and the loop. Idempotent."""
        if self.loop.is_closed():
            return
        task = self._task
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                self.loop.run_until_complete(task)
        elif task is not None and not task.cancelled():
            task.exception()  # retrieved: its failure was reported through a case result
        self.loop.run_until_complete(self.loop.shutdown_asyncgens())
        self.loop.close()
