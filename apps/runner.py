"""Running a command's async work: Ctrl-C and SIGTERM cancel it so it can clean up.

:func:`run_async` runs ``main()`` on a fresh event loop — a plain one, or a
``looptime`` virtual-time loop for an in-process ``sim://`` array — with SIGINT
and SIGTERM handlers that **cancel the main task** instead of killing the
process. The cancellation unwinds through the command's ``finally`` blocks and
``except CancelledError`` handlers, which is where a client that moved a tile
puts it in safe hold (:func:`tilenet.coordinator.safe_hold`, a Hold to the tile).
When the work has unwound, :class:`Interrupted` is raised with the signal and
what the clean-up reported through :func:`note_on_interrupt`; ``apps.cli.main``
prints it in one line and exits 128 + the signal number (130 for SIGINT, 143
for SIGTERM). A second signal cancels the clean-up too.
"""

from __future__ import annotations

import asyncio
import contextlib
import contextvars
import signal
from collections.abc import Callable, Coroutine, Iterator
from types import FrameType
from typing import Any, TypeVar

__all__ = ["Interrupted", "note_on_interrupt", "run_async", "sigterm_as_interrupt"]

T = TypeVar("T")

_NOTES: contextvars.ContextVar[list[str] | None] = contextvars.ContextVar(
    "tilenet_interrupt_notes", default=None
)


class Interrupted(Exception):
    """The work was stopped by signal ``signum``; ``notes``: what the clean-up did."""

    def __init__(self, signum: int, notes: list[str]) -> None:
        self.signum = signum
        self.notes = list(notes)
        super().__init__(self.line())

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process killed by it."""
        return 128 + self.signum

    def line(self) -> str:
        name = signal.Signals(self.signum).name
        text = f"stopped ({name})"
        return text + "; " + "; ".join(self.notes) if self.notes else text


def note_on_interrupt(text: str) -> None:
    """Say what the clean-up did (e.g. "tile (1, 1) left in safe hold"), for the
    one line printed if the work is interrupted. A no-op outside :func:`run_async`."""
    notes = _NOTES.get()
    if notes is not None and text not in notes:
        notes.append(text)


class _Signals:
    def __init__(self) -> None:
        self.signum: int | None = None

    def fire(self, signum: int, task: asyncio.Task[Any]) -> None:
        if self.signum is None:
            self.signum = signum
        task.cancel()


def run_async(main: Callable[[], Coroutine[Any, Any, T]], *, virtual: bool = False) -> T:
    """Run ``main()`` to completion (see the module docstring); raises :class:`Interrupted`.

    ``virtual``: on a ``looptime`` loop (:func:`sim.virtual_array.run_virtual`),
    for an in-process ``sim://`` array; else on a plain asyncio loop.
    """
    signals = _Signals()
    notes: list[str] = []

    async def guarded() -> T:
        loop = asyncio.get_running_loop()
        me = asyncio.current_task()
        installed: list[int] = []
        if me is not None:
            for signum in (int(signal.SIGINT), int(signal.SIGTERM)):
                try:
                    loop.add_signal_handler(signum, signals.fire, signum, me)
                except (NotImplementedError, RuntimeError, ValueError):
                    continue  # not the main thread, or no signals on this platform
                installed.append(signum)
        try:
            return await main()
        finally:
            for signum in installed:
                loop.remove_signal_handler(signum)

    token = _NOTES.set(notes)
    try:
        if virtual:
            from sim.virtual_array import run_virtual  # only sim:// arrays need the simulator

            result = run_virtual(guarded)
        else:
            result = asyncio.run(guarded())
    except BaseException:
        if signals.signum is not None:
            raise Interrupted(signals.signum, notes) from None
        raise
    finally:
        _NOTES.reset(token)
    if signals.signum is not None:  # the work swallowed the cancellation: still report it
        raise Interrupted(signals.signum, notes)
    return result


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[list[int]]:
    """For synchronous work that runs its own loop: SIGTERM is delivered as Ctrl-C
    (SIGINT), so it goes the same way — through :class:`asyncio.Runner`'s handler
    (cancel the main task, then KeyboardInterrupt) when one runs, else Python's own
    — and the same ``except KeyboardInterrupt`` clean-up runs. Yields the list the
    signal numbers received are appended to (SIGINT: none)."""
    received: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        on_sigint = signal.getsignal(signal.SIGINT)
        if callable(on_sigint):  # asyncio.Runner's, or Python's default_int_handler
            on_sigint(signal.SIGINT, frame)
        else:  # SIGINT ignored (a background job of a shell): stop all the same
            raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield received
        return
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)
