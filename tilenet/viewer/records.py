"""Run records as the viewer reads them, from a live run or from a recording file.

A *record* is what a run recorder stores (:mod:`tilenet.coordinator.recording`):
a kind, a loop time ``t`` (s, or None) and the kind's fields. The viewer
consumes records only — the coordinator's events turned into records
(:meth:`~tilenet.coordinator.Event.record`), the view feed's own kinds below,
or the lines of a recording — so a live run and its replay go through the one
code path (:class:`~tilenet.viewer.scene.Scene`).

Kinds the view feeds add to a recording (the coordinator's kinds are declared
in :data:`tilenet.coordinator.EVENTS`)::

    {"kind": "scene", "t": 0.0, "geometry": {...ArrayGeometry...},
     "objects": [{"key": "0", "kind": "cube", "height": 40.0, "radius": 28.3,
                  "start": [x, y], "targets": [[x, y], ...]}], "source": "sim", ...}
    {"kind": "target", "t": 5.1, "object": "0", "x": 150.5, "y": -110.5}
    {"kind": "plates", "t": 1.01, "theta_measured": [[[θ1, θ2, θ3], ...], ...],
     "theta_setpoint": [[[...]]]}                    # (rows, cols, 3) rad, tile frame
    {"kind": "objects", "t": 1.0083, "objects": [{"key": "0", "x": .., "y": .., "z": ..,
     "on_array": true}]}                             # mm array frame, physics truth
    {"kind": "sheet", "t": 1.2, "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...],
     "face_kind": [0, 1, ...]}                       # faces only when they change
    {"kind": "link", "t": 1.2, "sent": 120, "retransmissions": 3, "replies": 117, ...}

:func:`read_recording` reads a JSON-lines or MCAP recording (the ``mcap`` extra
for the latter) in the order it was written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tilenet.geometry import ArrayGeometry

__all__ = [
    "Record",
    "RecordingError",
    "geometry_field",
    "grid_field",
    "json_safe",
    "point_field",
    "read_recording",
    "text_or_none",
    "tile_field",
]

_FORMAT = "tilenet-run"


@dataclass(frozen=True, slots=True)
class Record:
    """One record: ``kind``, loop time ``t`` (s; None for the header) and ``fields``."""

    kind: str
    t: float | None
    fields: Mapping[str, Any]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Record:
        """A record from its stored form ``{"kind": ..., "t": ..., **fields}``."""
        fields = {k: v for k, v in data.items() if k not in ("kind", "t")}
        t = data.get("t")
        return cls(str(data["kind"]), None if t is None else float(t), fields)


class RecordingError(ValueError):
    """A recording that cannot be read: ``path``, where (``line`` for JSON lines,
    or 0) and what was expected instead."""

    def __init__(self, path: str | Path, reason: str, line: int = 0) -> None:
        self.path, self.reason, self.line = str(path), reason, line
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {reason}")


def json_safe(value: Any) -> Any:
    """``value`` as a recorder stores it: tuples and numpy arrays become lists, numpy
    scalars Python numbers, NaN and infinities None (what a replay reads back)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    return value


def read_recording(path: str | Path) -> tuple[Record, list[Record]]:
    """(header, records in written order) of a run recording.

    ``*.mcap``: MCAP (needs ``mcap``; the header is the ``tilenet-run``
    metadata); anything else: JSON lines. Raises :class:`RecordingError` for
    a missing file, a file that is not a tilenet run recording, or a corrupt
    line, and :class:`ImportError` naming the extra when ``mcap`` is missing.
    """
    p = Path(path)
    if not p.is_file():
        raise RecordingError(p, "no such file (expected a run recording, .jsonl or .mcap)")
    if p.suffix == ".mcap":
        return _read_mcap(p)
    records = list(_json_lines(p))
    if not records or records[0].kind != "header" or records[0].fields.get("format") != _FORMAT:
        raise RecordingError(
            p, f"not a tilenet run recording (first line must be a {_FORMAT} header)"
        )
    return records[0], records[1:]


def _json_lines(path: Path) -> Iterator[Record]:
    with open(path, encoding="utf-8", errors="replace") as fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                data = json.loads(line)
            except json.JSONDecodeError as exc:
                raise RecordingError(path, f"not JSON ({exc.msg})", n) from None
            if not isinstance(data, dict) or not isinstance(data.get("kind"), str):
                raise RecordingError(path, "expected an object with a 'kind'", n)
            t = data.get("t")
            if t is not None and not isinstance(t, int | float):
                raise RecordingError(path, f"'t' must be a number of seconds, got {t!r}", n)
            yield Record.from_dict(data)


def _read_mcap(path: Path) -> tuple[Record, list[Record]]:
    try:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "reading MCAP needs the optional extra: pip install 'tilenet[mcap]'"
        ) from exc
    header: dict[str, Any] | None = None
    records: list[Record] = []
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            for meta in reader.iter_metadata():
                if meta.name == _FORMAT:
                    header = _mcap_header(meta.metadata)
            with open(path, "rb") as fh2:
                for _, _, msg in make_reader(fh2).iter_messages(log_time_order=False):
                    records.append(Record.from_dict(json.loads(msg.data)))
    except (McapError, json.JSONDecodeError, KeyError, EOFError, ValueError) as exc:
        raise RecordingError(path, f"not a readable MCAP run recording ({exc})") from None
    if header is None:
        raise RecordingError(path, f"no '{_FORMAT}' metadata: not a tilenet run recording")
    return Record("header", None, header), records


def _mcap_header(meta: Mapping[str, str]) -> dict[str, Any]:
    """The header fields from MCAP metadata (values JSON-encoded, as McapRecorder writes)."""
    out: dict[str, Any] = {}
    for key, text in meta.items():
        try:
            out[key] = json.loads(text)
        except json.JSONDecodeError:
            out[key] = text
    return out


# ------------------------------------------------- fields, as the scene reads them


def text_or_none(value: object) -> str | None:
    """``str(value)``, None kept."""
    return None if value is None else str(value)


def point_field(value: object) -> tuple[float, float] | None:
    """(x, y) from a two-number list, else None."""
    if isinstance(value, list | tuple) and len(value) == 2:
        x, y = value
        if isinstance(x, int | float) and isinstance(y, int | float):
            return (float(x), float(y))
    return None


def tile_field(value: object, geom: ArrayGeometry) -> tuple[int, int] | None:
    """(row, col) from a two-number list, if on ``geom``'s grid; else None."""
    if not (isinstance(value, list | tuple) and len(value) == 2):
        return None
    r, c = int(value[0]), int(value[1])
    return (r, c) if 0 <= r < geom.rows and 0 <= c < geom.cols else None


def grid_field(value: object, geom: ArrayGeometry) -> npt.NDArray[np.float64] | None:
    """A (rows, cols, 3) float grid from nested lists (None entries → NaN), or None."""
    if not isinstance(value, list):
        return None
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return arr if arr.shape == (geom.rows, geom.cols, 3) else None


def geometry_field(fields: Mapping[str, Any]) -> ArrayGeometry | None:
    """The geometry a header or scene record gives: ``geometry`` (a full
    ArrayGeometry mapping) or ``rows``/``cols``; None if neither (or invalid)."""
    data = fields.get("geometry")
    if isinstance(data, dict):
        try:
            return ArrayGeometry.model_validate(data)
        except ValueError:
            pass
    rows, cols = fields.get("rows"), fields.get("cols")
    if isinstance(rows, int) and isinstance(cols, int) and rows >= 1 and cols >= 1:
        try:
            return ArrayGeometry(rows=rows, cols=cols)
        except ValueError:
            return None
    return None
