"""A JSON-lines text file written one line at a time, owned or borrowed.

Shared by the run recorder (:mod:`tilenet.coordinator.recording`) and the
track recorder (:mod:`tilenet.tracking.replay`); each formats its own lines.
:class:`ClosingContext` gives any writer with ``close()`` its ``with`` block.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import IO, Self

__all__ = ["ClosingContext", "JsonLinesWriter"]


class ClosingContext:
    """``with`` support for a writer with :meth:`close`: leaving the block closes it."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class JsonLinesWriter(ClosingContext):
    """Writes lines to ``target`` (a path, opened for writing as UTF-8, or an open text file).

    A file opened from a path is closed by :meth:`close`; a file passed in is only
    flushed, since its owner closes it. Counted lines flush every ``flush_every``
    so that a crash loses at most that many. Use as a context manager or call
    :meth:`close`.
    """

    def __init__(self, target: str | Path | IO[str], *, flush_every: int) -> None:
        if isinstance(target, str | Path):
            self._file: IO[str] = open(target, "w", encoding="utf-8")  # noqa: SIM115
            self._owns = True
        else:
            self._file = target
            self._owns = False
        self._flush_every = flush_every
        #: Lines written through :meth:`_write_line`.
        self.lines = 0

    def _write_line(self, text: str) -> None:
        """Append ``text`` (one JSON document, no newline) as a counted line."""
        self._file.write(text + "\n")
        self.lines += 1
        if self.lines % self._flush_every == 0:
            self._file.flush()

    def close(self) -> None:
        if self._file.closed:
            return
        self._file.flush()
        if self._owns:
            self._file.close()
