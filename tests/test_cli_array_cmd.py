"""``tilenet array``: every tile at once, on a served array (a pty), one program after another;
a LATCHED refusal says what to do, and what it says works."""

from __future__ import annotations

import json

import pytest

from apps.cli import main
from tests.cli_served import ServedArray, tilenet


def test_estop_latches_every_tile_and_resume_all_clears_it() -> None:
    with ServedArray("--array", "2x2", "--duration", "300") as served:
        port = served.port
        estop = tilenet("array", "--port", port, "estop")
        latched = tilenet("array", "--port", port, "state", "--json")
        refused = tilenet("tile", "--port", port, "--tile", "1,0", "pose", "0", "0.1", "90")
        resume = tilenet("array", "--port", port, "resume", "--all")
        moved = tilenet("tile", "--port", port, "--tile", "1,0", "pose", "0", "0.1", "90")
        hold = tilenet("array", "--port", port, "hold", "--tile", "0,1", "--tile", "1,1")
        held = tilenet("array", "--port", port, "state", "--json")
    assert estop.returncode == 0, estop.stderr
    assert estop.stdout.strip() == "estop: 4 of 4 tile(s) acknowledged"
    states = json.loads(latched.stdout)
    assert [s["tile"] for s in states] == [[0, 0], [0, 1], [1, 0], [1, 1]]
    assert all("ESTOP_LATCHED" in s["faults"] for s in states)
    assert refused.returncode == 4
    assert refused.stderr.count("\n") == 1
    assert "refused: LATCHED (detail 0) by tile (1, 0) to SetPose" in refused.stderr
    # The hint is a command that works as written:
    assert f"tilenet array --port {port} resume --all" in refused.stderr
    assert resume.returncode == 0, resume.stderr
    assert resume.stdout.strip() == "resume: 4 of 4 tile(s) acknowledged"
    assert moved.returncode == 0, moved.stderr
    assert moved.stdout.startswith("pose taken by (1, 0)")
    assert hold.stdout.strip() == "hold: 2 of 2 tile(s) acknowledged"
    modes = {tuple(s["tile"]): s["mode"] for s in json.loads(held.stdout)}
    assert modes[(0, 1)] == modes[(1, 1)] == "SAFE_HOLD"
    assert modes[(0, 0)] == "IDLE"  # not named: not held
    assert not any("LATCHED" in f for s in json.loads(held.stdout) for f in s["faults"])


def test_array_state_on_sim(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["array", "--port", "sim://2x3", "state"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 6
    assert lines[0] == "tile (0, 0): IDLE, moving False, faults NOT_CALIBRATED"
    assert lines[-1].startswith("tile (1, 2): IDLE")
