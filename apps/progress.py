"""Progress of long work: a bar on a terminal, plain lines when not one.

One helper for every command that takes a while (conformance cases, workspace
sweeps, benchmark runs, ``tilenet sweep``):

* :func:`progress` wraps an iterable — ``for case in progress(cases, label="cases")``;
* :func:`progress_task` is the same for work driven by callbacks — it yields a
  :class:`ProgressTask` whose :meth:`~ProgressTask.advance` (count) or
  :meth:`~ProgressTask.update` (fraction done, or count done) is called as the work goes.

Where it goes: ``stream`` (default ``sys.stderr``, so stdout keeps only the
results a script may parse). When the stream is a terminal, a rich progress bar
is drawn and removed when the work ends (lines printed meanwhile appear above
it). Otherwise one plain line per tenth of the total — ``label: 7/23 (30 %)`` —
or, with no total, one line every ``every`` items; ``plain=False`` prints
nothing then (for callers whose own output already says how far they are).
``enabled=False`` turns both off (``--json`` output, a quiet flag).
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterable, Iterator
from typing import Any, Protocol, TextIO, TypeVar

__all__ = ["ProgressTask", "progress", "progress_task"]

T = TypeVar("T")

#: Plain (non-terminal) output: one line each time this fraction of the total is passed.
PLAIN_STEP = 0.1


class ProgressTask(Protocol):
    """What :func:`progress_task` yields: tell it how far the work is."""

    def advance(self, n: float = 1) -> None:
        """``n`` more items done."""

    def update(self, completed: float) -> None:
        """``completed`` items done so far (a fraction of 1 when the total is 1.0)."""


class _Silent:
    def advance(self, n: float = 1) -> None:
        pass

    def update(self, completed: float) -> None:
        pass


class _PlainLines:
    """One line per :data:`PLAIN_STEP` of ``total`` (or every ``every`` items)."""

    def __init__(self, label: str, total: float | None, stream: TextIO, every: int) -> None:
        self.label = label
        self.total = total if total is not None and total > 0 else None
        self.stream = stream
        self.every = max(1, every)
        self.done = 0.0
        self._last_step = 0

    def advance(self, n: float = 1) -> None:
        self.update(self.done + n)

    def update(self, completed: float) -> None:
        self.done = completed
        if self.total is None:
            step = int(completed // self.every)
        else:
            step = math.floor(min(completed, self.total) / self.total / PLAIN_STEP + 1e-9)
        if step > self._last_step:
            self._last_step = step
            self._write()

    def _write(self) -> None:
        if self.total is None:
            line = f"{self.label}: {self.done:g}"
        elif self.total == 1.0 and self.done <= 1.0:
            line = f"{self.label}: {100 * self.done:.0f} %"
        else:
            line = (
                f"{self.label}: {self.done:g}/{self.total:g} ({100 * self.done / self.total:.0f} %)"
            )
        with contextlib.suppress(OSError, ValueError):  # a closed pipe loses a progress line
            print(line, file=self.stream, flush=True)


class _RichBar:
    def __init__(self, bar: Any, task_id: Any) -> None:
        self._bar = bar
        self._id = task_id

    def advance(self, n: float = 1) -> None:
        self._bar.advance(self._id, n)

    def update(self, completed: float) -> None:
        self._bar.update(self._id, completed=completed)


@contextlib.contextmanager
def progress_task(
    label: str,
    total: float | None = None,
    *,
    stream: TextIO | None = None,
    plain: bool = True,
    enabled: bool = True,
    every: int = 10,
) -> Iterator[ProgressTask]:
    """Show the progress of one piece of work while the block runs (see the module docstring).

    ``total``: how many items (1.0 for a fraction), None if unknown.
    """
    out = stream if stream is not None else sys.stderr
    if not enabled:
        yield _Silent()
        return
    if not _is_terminal(out):
        yield _PlainLines(label, total, out, every) if plain else _Silent()
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    count = MofNCompleteColumn() if total is not None and total != 1.0 else TaskProgressColumn()
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        count,
        TimeElapsedColumn(),
        console=Console(file=out),
        transient=True,
    ) as bar:
        yield _RichBar(bar, bar.add_task(label, total=total))


def progress(
    iterable: Iterable[T],
    total: int | None = None,
    label: str = "working",
    *,
    stream: TextIO | None = None,
    plain: bool = True,
    enabled: bool = True,
    every: int = 10,
) -> Iterator[T]:
    """Yield the items of ``iterable``, showing how many are done (see the module docstring).

    ``total`` defaults to ``len(iterable)`` when it has one.
    """
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    with progress_task(
        label, total, stream=stream, plain=plain, enabled=enabled, every=every
    ) as task:
        for item in iterable:
            yield item
            task.advance()


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # no isatty, or closed
        return False
