"""Replaying a recorded run into the simulator (sim.replay), tested with a
recording made on the virtual array: the replayed object follows the tracked
one; a wrong replay is caught; bad recordings get one clear error."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import structlog

from sim.closed_loop import SimRunSpec, simulate
from sim.physics import ObjectKind
from sim.replay import RecordedRun, RecordingError, load_recording, replay
from tilenet.control import CommandKind

SPEC = SimRunSpec(
    object=ObjectKind.CUBE,
    start=(-130.5, -130.5),
    targets=((150.5, -110.5),),
    physics="25d",
    noise_mm=0.3,
    latency_s=0.01,
    phi_meaning="plate_tilt",
    timeout_s=30.0,
)


@pytest.fixture(scope="module")
def recorded() -> list[dict[str, Any]]:
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    result = simulate(SPEC)
    assert result.reached
    return [json.loads(line) for line in result.record.splitlines() if line.strip()]


def test_a_replayed_run_follows_the_tracked_object(recorded: list[dict[str, Any]]) -> None:
    run = load_recording(recorded)
    assert (run.rows, run.cols) == (2, 2)
    assert run.start == pytest.approx(SPEC.start, abs=2.0)
    result = replay(run, object="cube", physics="25d", track_latency_s=SPEC.latency_s)
    assert len(result.error_mm) > 0.8 * len(run.track)
    # The same physics, the same commands at the same times: the path is the
    # tracked one but for the tracker's noise and up to a tick of timing.
    assert result.rms_mm < 4.0
    assert result.final_mm < 3.0
    assert result.simulated[-1, 0] == pytest.approx(run.track[-1, 0], abs=0.1)
    record = [json.loads(line) for line in result.record.splitlines() if line.strip()]
    sent = [r for r in record if r["kind"] == "commands"]
    assert len(sent) >= 0.8 * sum(1 for r in recorded if r["kind"] == "commands")


def test_a_replay_out_of_step_is_caught(recorded: list[dict[str, Any]]) -> None:
    """The same commands two seconds late: the error shows it."""
    run = load_recording(recorded)
    late = RecordedRun(
        run.rows,
        run.cols,
        run.t0,
        tuple((t + 2.0, c) for t, c in run.timeline),
        run.track,
        run.duration,
        run.header,
    )
    result = replay(late, object="cube", physics="25d")
    assert result.max_mm > 30.0


def test_the_timeline_applies_each_change() -> None:
    rows = [
        {"kind": "header", "format": "tilenet-run", "version": 1, "rows": 1, "cols": 2},
        {"kind": "state", "t": 10.0},
        {"kind": "track", "t": 10.0, "x": -130.5, "y": 0.0, "z": 120.0, "valid": True},
        {
            "kind": "commands",
            "t": 10.0,
            "move": [[0, 0, 0.0, 0.1, 90.0]],
            "vibrate": [],
            "hold": [],
        },
        {"kind": "commands", "t": 11.0, "move": [], "vibrate": [], "hold": [[0, 1]]},
        {"kind": "commands", "t": 12.0, "move": [], "vibrate": [[0, 0]], "hold": []},
        {"kind": "event", "t": 13.0, "event": "safe_hold", "tiles": 2, "of": 2},
        {"kind": "track", "t": 13.5, "x": -120.0, "y": 0.0, "z": 120.0, "valid": False},
    ]
    run = load_recording(rows, vibrate_amplitude_mm=4.0, vibrate_frequency_hz=8.0)
    assert run.duration == pytest.approx(3.5)
    assert len(run.track) == 1  # the invalid sample is not a position
    first = run.commands_at(0.5)
    assert first.kinds[0, 0] == CommandKind.MOVE
    np.testing.assert_allclose(first.poses[0, 0], (0.0, 0.1, 90.0))
    assert run.commands_at(1.5).kinds[0, 1] == CommandKind.HOLD
    vib = run.commands_at(2.5)
    assert vib.kinds[0, 0] == CommandKind.VIBRATE
    assert (vib.vibrate_amplitude_mm, vib.vibrate_frequency_hz) == (4.0, 8.0)
    np.testing.assert_allclose(vib.poses[0, 0], (0.0, 0.1, 90.0))
    assert (run.commands_at(3.2).kinds == CommandKind.HOLD).all()


def test_bad_recordings_get_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="tilenet-run header"):
        load_recording([{"kind": "track", "t": 0.0, "x": 0, "y": 0, "z": 0, "valid": True}])
    header = {"kind": "header", "format": "tilenet-run", "version": 1, "rows": 2, "cols": 2}
    with pytest.raises(RecordingError, match="control tick"):
        load_recording([header])
    with pytest.raises(RecordingError, match="'commands' record"):
        load_recording([header, {"kind": "state", "t": 1.0}])
    missing = tmp_path / "nowhere.jsonl"
    with pytest.raises(RecordingError, match="readable recording"):
        load_recording(missing)
    garbled = tmp_path / "garbled.jsonl"
    garbled.write_text('{"kind": "header", "format": "tilenet-run"}\nnot json\n')
    with pytest.raises(RecordingError, match="one JSON object per line"):
        load_recording(garbled)


def test_a_recording_file_loads_as_its_records(
    recorded: list[dict[str, Any]], tmp_path: Path
) -> None:
    path = tmp_path / "run.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in recorded))
    from_file, in_memory = load_recording(path), load_recording(recorded)
    assert len(from_file.timeline) == len(in_memory.timeline)
    np.testing.assert_array_equal(from_file.track, in_memory.track)
