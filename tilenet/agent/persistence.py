"""Per-tile persistent storage of calibration and configuration.

The firmware keeps its calibration (encoder zero and direction per leg) and its
configuration in EEPROM/flash so they survive a power cycle. The agent does the
same through a :class:`TileStore`, injected at construction:

* :class:`MemoryStore` — a dict; survives an agent restart inside one process
  (pass the same store to the restarted agent), used by the simulator and tests.
* :class:`JsonFileStore` — one JSON file per tile, written atomically
  (write a temporary file, then rename) so a crash mid-write loses nothing.

Records are plain JSON-able dicts keyed by section name (``"calibration"``,
``"config"``); the agent owns their schema. A store failure raises
:class:`StoreError` naming the path and the cause; the agent reports it as a
nack and never moves a motor because of it.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Protocol

__all__ = ["JsonFileStore", "MemoryStore", "StoreError", "TileStore"]

Record = dict[str, Any]


class StoreError(Exception):
    """A record could not be read or written. ``where`` names the file or store."""

    def __init__(self, where: str, problem: str) -> None:
        self.where = where
        self.problem = problem
        super().__init__(f"{where}: {problem}")


class TileStore(Protocol):
    """Where one tile keeps its persistent records."""

    def load(self, section: str) -> Record | None:
        """The stored record of ``section``, or ``None`` if never saved."""
        ...

    def save(self, section: str, record: Record) -> None:
        """Replace the record of ``section``; durable when this returns."""
        ...


class MemoryStore:
    """An in-process store (a dict of JSON round-tripped copies)."""

    def __init__(self) -> None:
        self._data: dict[str, str] = {}

    def load(self, section: str) -> Record | None:
        text = self._data.get(section)
        return None if text is None else dict(json.loads(text))

    def save(self, section: str, record: Record) -> None:
        # Round-trip through JSON so what is stored is what a file would hold.
        try:
            self._data[section] = json.dumps(record, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise StoreError("<memory>", f"record {section!r} is not JSON-able: {exc}") from exc


class JsonFileStore:
    """One JSON file per tile: ``{section: record, ...}``, replaced atomically."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def _read_all(self) -> dict[str, Record]:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return {}
        except OSError as exc:
            raise StoreError(str(self.path), f"cannot read: {exc}") from exc
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise StoreError(str(self.path), f"not valid JSON: {exc}") from exc
        if not isinstance(data, dict):
            raise StoreError(str(self.path), f"expected a JSON object, got {type(data).__name__}")
        return data

    def load(self, section: str) -> Record | None:
        record = self._read_all().get(section)
        if record is not None and not isinstance(record, dict):
            raise StoreError(
                str(self.path), f"section {section!r}: expected an object, got {record!r}"
            )
        return record

    def save(self, section: str, record: Record) -> None:
        data = self._read_all()
        data[section] = record
        try:
            text = json.dumps(data, sort_keys=True, indent=1)
        except (TypeError, ValueError) as exc:
            raise StoreError(str(self.path), f"record {section!r} is not JSON-able: {exc}") from exc
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, self.path)
        except OSError as exc:
            raise StoreError(str(self.path), f"cannot write: {exc}") from exc
