"""``tilenet run``: dry run against the pty-bridged virtual array (``tilenet sim serve``
in a subprocess, a real pseudo-terminal), a full run over ``sim://``, usage errors."""

from __future__ import annotations

import asyncio
import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from apps.cli import main
from firmware_proto.enums import TileMode
from firmware_proto.link import open_link
from firmware_proto.session import HostSession
from tests.cli_served import LoopThread, ServedArray
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.tracking import TrackRecorder, TrackSample


@pytest.fixture
def served_array() -> Iterator[str]:
    """``tilenet sim serve --array 2x2`` in a subprocess; yields the pty path it prints."""
    with ServedArray("--array", "2x2", "--duration", "120", start_timeout_s=30.0) as served:
        yield served.port


async def _tile_states(port: str) -> dict[tuple[int, int], tuple[TileMode, tuple[float, ...]]]:
    link = await open_link(port)
    try:
        # A fresh session would restart at seq 1, which the tiles' duplicate filter
        # (2 s window) still remembers from the dry run's session: start elsewhere.
        async with HostSession(link, retry=DEFAULT_RETRY, first_seq=40_000) as session:
            client = ArrayClient(session, grid=(2, 2))
            out = {}
            for rc in [(0, 0), (0, 1), (1, 0), (1, 1)]:
                rep = await client.state(rc)
                out[rc] = (rep.mode, (rep.delta, rep.phi, rep.r))
            return out
    finally:
        await link.close()


def _run_replay(track: Path, record: Path, *extra: str) -> int:
    """``tilenet run`` on sim://2x2 to (140, 130.5) following the recorded ``track``."""
    argv = ["run", "--port", "sim://2x2", "--tracker", f"replay:{track}", "--target=140,130.5"]
    return main([*argv, "--record", str(record), "--quiet", *extra])


def test_dry_run_against_the_pty_bridged_virtual_array(
    served_array: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "run",
            "--port",
            served_array,
            "--target=150.5,-110.5",
            "--start=-130.5,130.5",
            "--dry-run",
            "--json",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    report = json.loads(out)
    assert code == 0, out
    assert report["ok"] is True
    assert len(report["topology"]["tiles"]) == 4
    assert report["strain_margin"] == pytest.approx(0.45)
    plan = report["plan"]
    assert plan["start_region"] == "TILE(0,0)"
    assert plan["target_region"] == "TILE(1,1)"
    assert plan["path"][0] == "TILE(0,0)"
    assert plan["path"][-1] == "TILE(1,1)"
    assert len(plan["transitions"]) == len(plan["path"]) - 1
    first = plan["transitions"][0]
    # The shipped table reads φ as plate tilt: 25° of tilt is 12.5° of polar angle,
    # in reach, so nothing is saturated (under "polar" the NW tile would be).
    assert first["saturated"] == []
    # Nothing moved and no watchdog was armed: every tile idle at the neutral pose.
    states = asyncio.run(_tile_states(served_array))
    for mode, pose in states.values():
        assert mode is TileMode.IDLE
        assert pose[1] == pytest.approx(0.0, abs=2e-3)  # from encoder counts (14 bit)
        assert pose[2] == pytest.approx(90.0, abs=0.1)


def test_dry_run_flags_what_the_tiles_would_refuse(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "warn.toml"
    cfg.write_text('material_policy = "warn"\nphi_meaning = "polar"\n')
    code = main(
        [
            "run",
            "--port",
            # Tighter than the default margin (0.45), under which this set passes.
            "sim://2x2?strain_margin=0.3",
            "--target=150.5,130.5",
            "--start=-130.5,130.5",
            "--dry-run",
            "--config",
            str(cfg),
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 1
    assert "problem: INTER_TILE((0,0),(0,1))→TILE(0,1): material violations" in out
    assert "dry run found problems" in out


def test_full_run_over_sim_with_a_replayed_track(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "track.jsonl"
    with TrackRecorder(rec) as w:
        t = 0.0
        for end, (x, y) in ((3.5, (-130.5, 130.5)), (4.5, (0.0, 130.5)), (9.0, (140.0, 130.5))):
            while t < end:
                w.write(TrackSample(t, x, y, 25.0))
                t = round(t + 0.02, 6)
    run_log = tmp_path / "run.jsonl"
    code = _run_replay(rec, run_log, "--max-time", "20", "--json")
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out
    assert out["reached"] is True
    assert out["path"] == ["TILE(0,0)", "INTER_TILE((0,0),(0,1))", "TILE(0,1)"]
    kinds = {json.loads(line)["kind"] for line in run_log.read_text().splitlines()}
    assert {"header", "track", "state", "pose_taken", "tile_state", "event", "outcome"} <= kinds


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--target=500,0", "--start=0,0", "--dry-run"], "target (500.0, 0.0) mm is off the array"),
        (["--target=0,0"], "--tracker is required"),
        (["--target=0", "--start=0,0", "--dry-run"], "--target: expected X,Y in mm"),
        (["--target=0,0", "--tracker", "ftp://x"], "scheme"),
        (["--target=0,0", "--start=0,0", "--dry-run", "--array", "nope.toml"], "--array must be"),
    ],
)
def test_usage_errors_are_one_line(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--port", "sim://2x2", *args])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_missing_port_is_reported(capsys: pytest.CaptureFixture[str]) -> None:
    missing = "/dev/tilenet-no-such-port"
    assert not os.path.exists(missing)
    code = main(["run", "--port", missing, "--target=0,130.5", "--start=0,0", "--dry-run"])
    assert code == 3
    err = capsys.readouterr().err
    assert err.startswith("tilenet run: error:")
    assert missing in err


def test_mcap_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mcap")
    from tilenet.coordinator import read_mcap_run

    rec = tmp_path / "track.jsonl"
    with TrackRecorder(rec) as w:
        for k in range(150):  # 3 s on the target tile
            w.write(TrackSample(k * 0.02, 140.0, 130.5, 25.0))
    out_file = tmp_path / "run.mcap"
    code = _run_replay(rec, out_file)
    assert code == 0, capsys.readouterr().out
    records = read_mcap_run(out_file)
    kinds = [r["kind"] for r in records]
    assert {"track", "state", "pose_taken", "outcome"} <= set(kinds)
    assert records[-1]["kind"] == "outcome"
    assert records[-1]["reached"] is True
    times = [r["t"] for r in records if "t" in r]
    assert times == sorted(times)


class _MotiveThread(LoopThread):
    """A FakeMotiveServer streaming one body at 100 Hz on its own loop and thread."""

    def __init__(self, body_id: int, position_mm: tuple[float, float, float]) -> None:
        super().__init__()
        self.body_id = body_id
        self.position_mm = position_mm
        self.port = 0

    async def serve(self, stop: asyncio.Event) -> None:
        from sim.tracking import FakeMotiveServer, motive_body_from_array

        async with FakeMotiveServer() as server:
            self.port = server.command_port
            self.started()
            k = 0
            while not stop.is_set():
                body = motive_body_from_array(self.body_id, self.position_mm)
                server.send_bodies([body], timestamp=k * 0.01)
                k += 1
                await asyncio.sleep(0.01)


def test_dry_run_takes_the_start_from_natnet(capsys: pytest.CaptureFixture[str]) -> None:
    with _MotiveThread(7, (130.5, -130.5, 25.0)) as motive:
        url = f"natnet://127.0.0.1:{motive.port}?mode=unicast&local=127.0.0.1"
        code = main(
            [
                "run",
                "--port",
                "sim://2x2",
                "--tracker",
                url,
                "--object-id",
                "7",
                "--target=-130.5,130.5",
                "--dry-run",
                "--json",
                "--quiet",
            ]
        )
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report["start_source"].startswith("tracker")
    assert report["plan"]["start"] == pytest.approx([130.5, -130.5], abs=1e-3)
    assert report["plan"]["start_region"] == "TILE(1,1)"
    assert report["plan"]["path"][-1] == "TILE(0,0)"
