"""Ctrl-C and SIGTERM on a client that moves tiles: the tiles are left in safe hold, the
one line says so, the exit code is 130 / 143 (docs/cli.md).

Over a served pty (``tilenet sim serve``) for ``tilenet tile … pose … --wait`` — the
tile's state is read afterwards by another program; ``sim://`` for ``tilenet run``.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from tests.cli_served import ServedArray, popen, tilenet
from tilenet.tracking import TrackRecorder, TrackSample


@pytest.mark.parametrize(
    ("signum", "code", "name"),
    [(signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM")],
)
def test_an_interrupted_pose_wait_leaves_the_tile_in_safe_hold(
    signum: int, code: int, name: str
) -> None:
    with ServedArray("--array", "2x2", "--duration", "300") as served:
        # A long move: δ 0 → 0.5 rad, φ 0 → 0.3 rad, r 90 → 60 mm takes about a second.
        mover = popen("tile", "--port", served.port, "--tile", "1,1", "pose", "0.5", "0.3", "60",
                      "--wait")  # fmt: skip
        assert mover.stdout is not None
        taken = mover.stdout.readline()
        assert taken.startswith("pose taken by (1, 1)"), mover.communicate(timeout=30)
        mover.send_signal(signum)
        out, err = mover.communicate(timeout=30)
        state = tilenet("tile", "--port", served.port, "--tile", "1,1", "state")
    assert mover.returncode == code, err
    assert err == f"tilenet tile: stopped ({name}); tile (1, 1) left in safe hold\n"
    assert "reached" not in out
    first = state.stdout.splitlines()[0]
    assert first.startswith("tile (1, 1): mode SAFE_HOLD, moving False"), state.stdout
    pose = state.stdout.splitlines()[1].split()  # "pose (array frame): δ … rad, φ … rad, r … mm"
    phi, r_mm = float(pose[7]), float(pose[-2])
    # Held where it was: not at the target (φ 0.3 rad, r 60 mm) it would have reached.
    assert abs(phi - 0.3) > 0.01 or abs(r_mm - 60.0) > 1.0, state.stdout


@pytest.mark.parametrize(
    ("signum", "code", "name"),
    [(signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM")],
)
def test_ctrl_c_and_sigterm_on_run_say_what_they_did(
    tmp_path: Path, signum: int, code: int, name: str
) -> None:
    rec = tmp_path / "still.jsonl"
    with TrackRecorder(rec) as w:
        for k in range(3000):  # 60 s of an object that never moves
            w.write(TrackSample(k * 0.02, -130.5, 130.5, 25.0))
    run = popen(
        "run",
        "--port",
        "sim://2x2",
        "--tracker",
        f"replay:{rec}",
        "--target=140,130.5",
        "--log-json",
    )
    try:
        assert run.stderr is not None
        for line in run.stderr:  # under way: the first phase change
            if '"event": "phase"' in line:
                break
        run.send_signal(signum)
        _, err = run.communicate(timeout=30)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == code
    events = [json.loads(ln) for ln in err.splitlines() if ln.startswith("{")]
    hold = [e for e in events if e["event"] == "safe_hold"]
    assert hold == [{**hold[0], "tiles": 4, "of": 4}]
    said = [ln for ln in err.splitlines() if ln.startswith("tilenet run")]
    assert said == [f"tilenet run: stopped ({name}); 4 of 4 tiles left in safe hold"]


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_on_conformance_holds_every_tile(signum: signal.Signals, code: int) -> None:
    with ServedArray("--array", "2x2", "--duration", "300") as served:
        suite = popen("conformance", "--port", served.port)
        assert suite.stdout is not None
        ran = 0
        for line in suite.stdout:  # a few cases in: tiles are being moved and restored
            ran += line.startswith(("PASS", "FAIL", "SKIP", "ERROR"))
            if ran == 4:
                break
        suite.send_signal(signum)
        _, err = suite.communicate(timeout=60)
        after = tilenet("array", "--port", served.port, "state", "--json")
    assert suite.returncode == code
    assert err == f"tilenet conformance: stopped ({signum.name}); Hold broadcast to every tile\n"
    assert {s["mode"] for s in json.loads(after.stdout)} == {"SAFE_HOLD"}
