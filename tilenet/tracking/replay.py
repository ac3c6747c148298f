"""Recorded tracks: a JSON-lines format, its writer and a replaying tracker.

Format (UTF-8, one JSON object per line)::

    {"format": "tilenet-track", "version": 1, ...}            optional header, line 1
    {"t": 0.0, "x": 12.5, "y": -3.0, "z": 25.0, "valid": true,
     "yaw": 0.1, "source_time": 1.25, "id": 1, "error_mm": 0.2}

``t`` (s, required, non-decreasing) is the loop time the sample arrived at;
``x``, ``y``, ``z`` are mm in the array frame (``null`` when ``valid`` is
false); ``valid`` defaults to true; ``yaw`` (rad), ``source_time`` (s), ``id``
and ``error_mm`` are optional. Blank lines are skipped. Unknown keys are an
error so that a typo is not silently ignored.

:class:`ReplayTracker` replays at the recorded pace (``speed`` × real time on
the loop clock, sample times rebased to the loop time at start) or, with
``speed=None``, as fast as the consumer pulls: each :meth:`sample` returns the
next line at once, timed on the recorded timeline rebased to the start.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
from collections.abc import Coroutine, Iterator
from pathlib import Path
from typing import IO, Any

from tilenet.jsonlines import JsonLinesWriter
from tilenet.tracking.base import DEFAULT_TIMEOUT_S, ObjectTracker, TrackSample
from tilenet.tracking.errors import RecordingFormatError, TrackerClosedError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ReplayTracker",
    "TrackRecorder",
    "read_track",
    "sample_to_json",
]

FORMAT_NAME = "tilenet-track"
FORMAT_VERSION = 1

_KEYS = {"t", "x", "y", "z", "valid", "yaw", "source_time", "id", "error_mm"}


def _num_or_none(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def sample_to_json(sample: TrackSample) -> str:
    """One recording line (no newline) for ``sample``."""
    rec: dict[str, Any] = {"t": sample.time}
    for key, value in (("x", sample.x), ("y", sample.y), ("z", sample.z)):
        rec[key] = _num_or_none(value)
    rec["valid"] = sample.valid
    if sample.yaw is not None:
        rec["yaw"] = sample.yaw
    if sample.source_time is not None:
        rec["source_time"] = sample.source_time
    if sample.object_id:
        rec["id"] = sample.object_id
    if sample.error_mm is not None:
        rec["error_mm"] = sample.error_mm
    return json.dumps(rec, allow_nan=False, separators=(",", ":"))


class TrackRecorder(JsonLinesWriter):
    """Writes samples to a recording, one line each; flushes every ``flush_every`` lines.

    Use as a context manager or call :meth:`close`. ``write`` is synchronous (a
    line is ~120 bytes; at 240 Hz that is 30 kB/s, well within a buffered file).
    The header line is not counted in :attr:`lines`.
    """

    def __init__(
        self,
        target: str | Path | IO[str],
        *,
        header: dict[str, Any] | None = None,
        flush_every: int = 64,
    ) -> None:
        super().__init__(target, flush_every=flush_every)
        head = {"format": FORMAT_NAME, "version": FORMAT_VERSION, **(header or {})}
        self._file.write(json.dumps(head, allow_nan=False) + "\n")

    def write(self, sample: TrackSample) -> None:
        self._write_line(sample_to_json(sample))


def _field_number(path: str, line: int, rec: dict[str, Any], key: str, *, null: bool) -> float:
    value = rec.get(key)
    if value is None and null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        want = "a finite number" + (" or null" if null else "")
        raise RecordingFormatError(path, line, f"{key!r}: {want}", value)
    return float(value)


def _parse_line(path: str, line: int, text: str) -> TrackSample | None:
    try:
        rec = json.loads(text)
    except ValueError as exc:
        raise RecordingFormatError(path, line, "a JSON object", f"{text[:60]!r} ({exc})") from exc
    if not isinstance(rec, dict):
        raise RecordingFormatError(path, line, "a JSON object", rec)
    if "format" in rec:
        if line != 1 or rec.get("format") != FORMAT_NAME or rec.get("version") != FORMAT_VERSION:
            raise RecordingFormatError(
                path,
                line,
                f"a header {{'format': {FORMAT_NAME!r}, 'version': {FORMAT_VERSION}}} on line 1",
                rec,
            )
        return None
    unknown = set(rec) - _KEYS
    if unknown:
        raise RecordingFormatError(path, line, f"only keys {sorted(_KEYS)}", sorted(unknown))
    if "t" not in rec:
        raise RecordingFormatError(path, line, "a time 't' (s)", rec)
    t = _field_number(path, line, rec, "t", null=False)
    valid = rec.get("valid", True)
    if not isinstance(valid, bool):
        raise RecordingFormatError(path, line, "'valid': true or false", valid)
    x = _field_number(path, line, rec, "x", null=not valid)
    y = _field_number(path, line, rec, "y", null=not valid)
    z = _field_number(path, line, rec, "z", null=True)
    opt: dict[str, float | None] = {}
    for key in ("yaw", "source_time", "error_mm"):
        opt[key] = (
            _field_number(path, line, rec, key, null=False) if rec.get(key) is not None else None
        )
    obj = rec.get("id", 0)
    if isinstance(obj, bool) or not isinstance(obj, int):
        raise RecordingFormatError(path, line, "'id': an integer", obj)
    return TrackSample(
        time=t,
        x=x,
        y=y,
        z=z,
        valid=valid,
        yaw=opt["yaw"],
        source_time=opt["source_time"],
        object_id=obj,
        error_mm=opt["error_mm"],
    )


def read_track(path: str | Path) -> list[TrackSample]:
    """All samples of a recording, validated. Raises :class:`RecordingFormatError`."""
    return list(_iter_track(Path(path)))


def _iter_track(path: Path) -> Iterator[TrackSample]:
    name = str(path)
    previous = -math.inf
    try:
        with open(path, encoding="utf-8") as f:
            for number, text in enumerate(f, start=1):
                if not text.strip():
                    continue
                sample = _parse_line(name, number, text)
                if sample is None:
                    continue
                if sample.time < previous:
                    raise RecordingFormatError(
                        name, number, f"'t' ≥ the previous line's {previous}", sample.time
                    )
                previous = sample.time
                yield sample
    except UnicodeDecodeError as exc:
        raise RecordingFormatError(name, 0, "UTF-8 text", str(exc)) from exc
    except OSError as exc:
        raise RecordingFormatError(name, 0, "a readable file", str(exc)) from exc


class ReplayTracker(ObjectTracker):
    """Replays a recording (path or list of samples).

    ``speed``: pace factor on the loop clock (1.0 = as recorded); None = as fast
    as :meth:`sample` is called. After the last sample, :meth:`sample` raises
    :class:`TrackerClosedError` with reason "end of recording", and
    :meth:`latest` keeps the last sample (so it goes STALE, as a silent source would).
    """

    def __init__(
        self,
        source: str | Path | list[TrackSample],
        *,
        speed: float | None = 1.0,
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        name = f"replay {source}" if not isinstance(source, list) else "replay <samples>"
        super().__init__(name=name, timeout_s=timeout_s)
        if speed is not None and not (speed > 0 and math.isfinite(speed)):
            raise ValueError(f"speed must be > 0 or None, got {speed!r}")
        # Validate the whole file before anything runs: a bad line 5000 should
        # fail now, not minutes into an experiment.
        self._samples = read_track(source) if not isinstance(source, list) else list(source)
        self.speed = speed
        self._index = 0
        self._t0 = 0.0

    def __len__(self) -> int:
        return len(self._samples)

    async def _open(self) -> None:
        self._t0 = asyncio.get_running_loop().time()
        if not self._samples:
            self._finish("end of recording")

    def _rebased(
        self, sample: TrackSample, first: float, now_base: float, scale: float
    ) -> TrackSample:
        return dataclasses.replace(sample, time=now_base + (sample.time - first) * scale)

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        return [self._pace()] if self.speed is not None and self._samples else []

    async def _pace(self) -> None:
        assert self.speed is not None
        loop = asyncio.get_running_loop()
        first = self._samples[0].time
        scale = 1.0 / self.speed
        for sample in self._samples:
            due = self._t0 + (sample.time - first) * scale
            delay = due - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            self._index += 1
            self._publish(self._rebased(sample, first, self._t0, scale))
        self._finish("end of recording")

    async def sample(self) -> TrackSample:
        if self.speed is not None or not self._started or self.closed:
            return await super().sample()
        if self._index >= len(self._samples):
            self._finish("end of recording")
            raise TrackerClosedError(self.name, "end of recording")
        sample = self._samples[self._index]
        self._index += 1
        out = self._rebased(sample, self._samples[0].time, self._t0, 1.0)
        self._publish(out)
        self._delivered = self._published
        await asyncio.sleep(0)  # a fast replay still lets other tasks run
        return out
