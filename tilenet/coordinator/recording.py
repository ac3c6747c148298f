"""Recording a run to JSON lines: object track, controller state, commands, tile poses.

A recorder receives the coordinator's events (:mod:`tilenet.coordinator.events`,
where every kind's fields, units and frames are declared). Format (UTF-8, one
JSON object per line, ``kind`` first)::

    {"kind": "header", "format": "tilenet-run", "version": 1, "rows": 2, "cols": 2, ...}
    {"kind": "track", "t": 1.02, "x": 12.5, "y": -3.0, "z": 25.0, "valid": true}
    {"kind": "state", "t": 1.02, "phase": "MOVING", "region": "TILE(0,0)", "next": "...",
     "time_in_region": 0.7, "moving": true, "tracking": "ok", "label": "..."}
    {"kind": "commands", "t": 1.02, "label": "TILE(0,0)→INTER_TILE((0,0),(0,1))",
     "move": [[0, 0, 0.0, 0.436, 90.0]], "vibrate": [], "hold": []}
    {"kind": "pose_taken", "t": 1.03, "tile": [0, 0], "requested": [0.0, 0.436, 90.0],
     "pose": [0.0, 0.27, 90.0], "saturated": true, "staged": false}
    {"kind": "tile_state", "t": 2.0, "tile": [0, 0], "pose": [...], "theta_target": [...],
     "theta_measured": [...], "moving": true, "mode": "MOVING", "faults": 0}
    {"kind": "event", "t": 3.1, "event": "phase", "old": "CENTRING", "new": "MOVING", ...}
    {"kind": "outcome", "t": 9.4, "phase": "REACHED", "reached": true, ...}

Every other event kind (``region_entered``, ``tile_dead``, ``link_dead``,
``refused``, ``no_reply``, ``safe_hold``, ...) is an ``event`` line like ``phase``.
Times are loop seconds; poses (δ rad array frame, φ rad, r mm); joint angles rad.
A ``track`` line carries the same fields as :mod:`tilenet.tracking.replay`'s
format, so the object track can be extracted and replayed.

:class:`McapRecorder` (optional extra ``tilenet[mcap]``) writes the same records
to an MCAP file: one JSON-encoded channel per kind, topic ``/tilenet/<kind>``,
log time = loop time in ns, the header as MCAP metadata ``tilenet-run``.
:func:`open_recorder` picks the format from the file suffix (``.mcap`` or not).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO, Any, Protocol

from tilenet.jsonlines import ClosingContext, JsonLinesWriter

__all__ = [
    "RUN_FORMAT",
    "McapRecorder",
    "Recorder",
    "RunRecorder",
    "open_recorder",
    "read_mcap_run",
    "read_run",
]

RUN_FORMAT = "tilenet-run"


def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf become null, tuples lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


class Recorder(Protocol):
    """What the coordinator writes records to."""

    def write(self, kind: str, t: float | None, **fields: Any) -> None: ...

    def close(self) -> None: ...


def _record_json(kind: str, t: float | None, fields: dict[str, Any]) -> str:
    """One record as compact JSON: ``kind`` first, then ``t`` (s) if given, then ``fields``."""
    rec: dict[str, Any] = {"kind": kind}
    if t is not None:
        rec["t"] = t
    rec.update(_clean(fields))
    return json.dumps(rec, allow_nan=False, separators=(",", ":"))


class RunRecorder(JsonLinesWriter):
    """Writes one JSON object per line; use as a context manager or call :meth:`close`."""

    def __init__(
        self, target: str | Path | IO[str], *, header: dict[str, Any] | None = None
    ) -> None:
        super().__init__(target, flush_every=256)
        self.write("header", None, format=RUN_FORMAT, version=1, **(header or {}))

    def write(self, kind: str, t: float | None, **fields: Any) -> None:
        """One line of ``kind`` at loop time ``t`` (s) with ``fields``."""
        self._write_line(_record_json(kind, t, fields))


def read_run(path: str | Path) -> list[dict[str, Any]]:
    """Every line of a run recording (for tests and analysis)."""
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]


class McapRecorder(ClosingContext):
    """The records of :class:`RunRecorder`, written to an MCAP file (needs ``mcap``).

    Raises :class:`ImportError` naming the extra when the package is missing.
    """

    def __init__(self, path: str | Path, *, header: dict[str, Any] | None = None) -> None:
        try:
            from mcap.writer import Writer
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "MCAP recording needs the optional extra: pip install 'tilenet[mcap]'"
            ) from exc
        self._file = open(path, "wb")  # noqa: SIM115
        # Any: the module is an optional extra, typed only where it is installed.
        self._writer: Any = Writer(self._file)
        self._writer.start(profile="", library="tilenet")
        meta = {"format": RUN_FORMAT, "version": "1"}
        meta.update({k: json.dumps(_clean(v)) for k, v in (header or {}).items()})
        self._writer.add_metadata("tilenet-run", meta)
        self._schema = self._writer.register_schema(
            name="tilenet.record",
            encoding="jsonschema",
            data=json.dumps({"type": "object"}).encode(),
        )
        self._channels: dict[str, int] = {}
        self._last_ns = 0
        self.lines = 0
        self._closed = False

    def write(self, kind: str, t: float | None, **fields: Any) -> None:
        channel = self._channels.get(kind)
        if channel is None:
            channel = self._writer.register_channel(
                topic=f"/tilenet/{kind}", message_encoding="json", schema_id=self._schema
            )
            self._channels[kind] = channel
        if t is not None and math.isfinite(t):
            self._last_ns = max(0, round(t * 1e9))
        data = _record_json(kind, t, fields).encode()
        self._writer.add_message(
            channel, log_time=self._last_ns, data=data, publish_time=self._last_ns
        )
        self.lines += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()


def open_recorder(path: str | Path, *, header: dict[str, Any] | None = None) -> Recorder:
    """An MCAP recorder for ``*.mcap``, else a JSON-lines :class:`RunRecorder`."""
    if Path(path).suffix == ".mcap":
        return McapRecorder(path, header=header)
    return RunRecorder(path, header=header)


def read_mcap_run(path: str | Path) -> list[dict[str, Any]]:
    """Every record of an MCAP run file, in log-time order (needs ``mcap``)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        return [json.loads(msg.data) for _, _, msg in reader.iter_messages(log_time_order=True)]
