"""The results of a sweep: one JSON line per finished run, appended as runs finish.

A line is ``{"key", "name", "status": "ok" | "error", "engine", "worker",
"params", "result" | "error"}``. :meth:`ResultStore.finished` reads the file
back — the last line of each key wins, and a line cut short by a crash is
skipped — so a sweep started again runs only what is not yet ``ok`` (a run that
raised is tried again). Lines are flushed as they are written.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["ResultStore"]


class ResultStore:
    """The JSON-lines results file at ``path`` (its folder is created)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def records(self) -> dict[str, dict[str, Any]]:
        """Every run's last record, by key (unreadable lines are skipped)."""
        out: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return out
        with open(self.path, encoding="utf-8") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short when the sweep was killed
                if isinstance(rec, dict) and isinstance(rec.get("key"), str):
                    out[rec["key"]] = rec
        return out

    def finished(self) -> dict[str, dict[str, Any]]:
        """The records of the runs that finished without error, by key."""
        return {k: r for k, r in self.records().items() if r.get("status") == "ok"}

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one record as a line and flush it to the file."""
        line = json.dumps(_clean(record), separators=(",", ":"), allow_nan=False)
        with open(self.path, "a", encoding="utf-8") as fh:
            if self._cut_short():
                fh.write("\n")  # end the line a killed sweep left unfinished
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def _cut_short(self) -> bool:
        """Whether the file's last line has no end (a sweep was killed writing it)."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return False
        with open(self.path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) != b"\n"

    def clear(self) -> None:
        """Forget every result (a fresh sweep)."""
        if self.path.exists():
            self.path.unlink()


def _clean(value: Any) -> Any:
    """JSON-safe: NaN and infinities become null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value
