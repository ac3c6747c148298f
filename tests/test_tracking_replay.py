"""Track recordings: TrackRecorder → file → ReplayTracker, and malformed files."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest

from sim.tracking import GroundTruthTracker
from tilenet.tracking import (
    RecordingFormatError,
    ReplayTracker,
    TrackerClosedError,
    TrackingState,
    TrackRecorder,
    TrackSample,
    read_track,
    tracker_from_url,
)


def circle() -> tuple[float, float, float, float]:
    t = asyncio.get_running_loop().time()
    return (100.0 * math.cos(t), 100.0 * math.sin(t), 25.0, t)


async def record(path: Path, seconds: float) -> list[TrackSample]:
    got: list[TrackSample] = []
    tracker = GroundTruthTracker(
        circle, rate_hz=50, noise_mm=0.5, seed=4, object_id=3, dropouts=[(0.4, 0.6)]
    )
    with TrackRecorder(path, header={"source": "test"}) as rec:
        async with tracker:
            loop = asyncio.get_running_loop()
            while loop.time() < seconds:
                s = await tracker.sample()
                rec.write(s)
                got.append(s)
    return got


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_record_and_replay_at_recorded_pace(tmp_path: Path) -> None:
    path = tmp_path / "track.jsonl"
    original = await record(path, 1.0)
    assert any(not s.valid for s in original)
    lines = path.read_text().splitlines()
    assert json.loads(lines[0]) == {"format": "tilenet-track", "version": 1, "source": "test"}
    assert len(lines) == len(original) + 1

    await asyncio.sleep(10.0)  # replay starts at a different loop time
    start = asyncio.get_running_loop().time()
    replayed: list[TrackSample] = []
    async with ReplayTracker(path) as replay:
        async for s in replay:
            replayed.append(s)
    assert len(replayed) == len(original)
    for a, b in zip(original, replayed, strict=True):
        assert b.time == pytest.approx(start + a.time - original[0].time)
        assert b.valid == a.valid
        assert b.object_id == 3
        if a.valid:
            assert (b.x, b.y, b.z, b.yaw) == (a.x, a.y, a.z, a.yaw)
        else:
            assert math.isnan(b.x)
        assert b.source_time == a.source_time
    # Paced replay took the recording's duration on the loop clock.
    assert asyncio.get_running_loop().time() == pytest.approx(
        start + original[-1].time - original[0].time
    )


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_replay_speed_and_end_of_recording(tmp_path: Path) -> None:
    path = tmp_path / "track.jsonl"
    original = await record(path, 1.0)
    duration = original[-1].time - original[0].time
    start = asyncio.get_running_loop().time()
    async with ReplayTracker(path, speed=2.0, timeout_s=0.1) as replay:
        await asyncio.sleep(duration / 2 + 0.01)
        last = replay.latest()
        assert last is not None
        assert last.x == original[-1].x
        # The newest sample is still handed out once, then the end is reported.
        assert await replay.sample() is last
        with pytest.raises(TrackerClosedError, match="end of recording"):
            await replay.sample()
        assert replay.closed
        await asyncio.sleep(0.2)
        assert replay.state() is TrackingState.STALE
    assert last.time == pytest.approx(start + duration / 2)


@pytest.mark.asyncio
@pytest.mark.looptime(start=0)
async def test_fast_replay_returns_every_line_without_waiting(tmp_path: Path) -> None:
    path = tmp_path / "track.jsonl"
    original = await record(path, 1.0)
    loop = asyncio.get_running_loop()
    start = loop.time()
    async with ReplayTracker(path, speed=None) as replay:
        got = [s async for s in replay]
        assert loop.time() == start  # no virtual time passed
        with pytest.raises(TrackerClosedError, match="end of recording"):
            await replay.sample()
    assert [s.x for s in got if s.valid] == [s.x for s in original if s.valid]
    assert got[-1].time == pytest.approx(start + original[-1].time - original[0].time)


def test_read_track_and_url(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    path.write_text(
        '{"t": 0.5, "x": 1, "y": 2, "z": 3}\n'
        "\n"
        '{"t": 0.6, "x": null, "y": null, "z": null, "valid": false, "id": 2}\n'
    )
    samples = read_track(path)
    assert len(samples) == 2
    assert samples[0].position == (1.0, 2.0, 3.0)
    assert samples[0].valid
    assert not samples[1].valid
    assert samples[1].object_id == 2
    fast = tracker_from_url(f"replay:{path}?speed=fast")
    assert isinstance(fast, ReplayTracker)
    assert fast.speed is None
    assert len(fast) == 2
    paced = tracker_from_url(f"replay://{path}?speed=0.5")
    assert isinstance(paced, ReplayTracker)
    assert paced.speed == 0.5


@pytest.mark.parametrize(
    ("text", "line", "match"),
    [
        ('{"t": 0, "x": 1, "y": 2, "z": 3}\nnot json\n', 2, "a JSON object"),
        ("[1, 2, 3]\n", 1, "a JSON object"),
        ('{"x": 1, "y": 2, "z": 3}\n', 1, "a time 't'"),
        ('{"t": 0, "x": "abc", "y": 2, "z": 3}\n', 1, "'x': a finite number"),
        ('{"t": 0, "x": 1, "y": 2}\n{"t": 1, "x": 1, "z": 3}\n', 2, "'y': a finite number"),
        ('{"t": 0, "x": 1, "y": 2, "z": 3, "valid": "yes"}\n', 1, "'valid': true or false"),
        ('{"t": 0, "x": 1, "y": 2, "z": 3, "colour": "red"}\n', 1, "only keys"),
        ('{"t": 1, "x": 1, "y": 2, "z": 3}\n{"t": 0.5, "x": 1, "y": 2, "z": 3}\n', 2, "previous"),
        ('{"t": true, "x": 1, "y": 2, "z": 3}\n', 1, "'t': a finite number"),
        ('{"t": 0, "x": 1, "y": 2, "z": 3, "id": 1.5}\n', 1, "'id': an integer"),
        (
            '{"t": 0, "x": 1, "y": 2, "z": 3}\n{"format": "tilenet-track", "version": 1}\n',
            2,
            "header",
        ),
        ('{"format": "other", "version": 1}\n', 1, "header"),
        ('{"t": 0, "x": 1, "y": 2, "z": 3, "yaw": "n"}\n', 1, "'yaw'"),
    ],
)
def test_malformed_lines_name_line_and_expectation(
    tmp_path: Path, text: str, line: int, match: str
) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text(text)
    with pytest.raises(RecordingFormatError, match=match) as info:
        ReplayTracker(path)
    assert info.value.line == line
    assert info.value.path == str(path)
    assert f"bad.jsonl:{line}:" in str(info.value)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(RecordingFormatError, match="a readable file"):
        read_track(tmp_path / "missing.jsonl")
    binary = tmp_path / "binary.jsonl"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(RecordingFormatError, match="UTF-8"):
        read_track(binary)
