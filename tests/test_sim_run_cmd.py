"""``tilenet sim run``: one short closed-loop run through the CLI, and its usage errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from apps.cli import main


def test_point_to_point_run_writes_outcome_record_and_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim"
    rc = main(
        [
            "sim",
            "run",
            "--array",
            "2x2",
            "--object",
            "puck",
            "--start",
            "-130.5,130.5",
            "--target",
            "130.5,130.5",
            "--seed",
            "1",
            "--timeout",
            "20",
            "--json",
            "--out",
            str(out),
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert printed["reached"] is True
    assert printed["path"] == ["TILE(0,0)", "INTER_TILE((0,0),(0,1))", "TILE(0,1)"]
    assert printed["spec"]["phi_meaning"] == "plate_tilt"
    record = json.loads((out / "run.json").read_text())
    assert record["reached"] is True
    assert len(record["trajectory"]) > 20
    assert record["trajectory"][0][1:3] == [-130.5, 130.5]
    png = out / "trajectory.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines()]
    taken = [ln for ln in lines if ln["kind"] == "pose_taken"]
    assert taken
    assert all(len(ln["pose"]) == 3 for ln in taken)
    assert lines[-1]["kind"] == "outcome"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--target", "1,2", "--cycle", "tiles"], "either --target or --cycle"),
        ([], "give a --target"),
        (["--target", "500,0"], "x in [-205.5, 205.5]"),
        (["--target", "abc"], "expected X,Y"),
        (["--target", "0,130.5", "--timeout", "0"], "--timeout: must be a time in (0,"),
        (["--target", "0,130.5", "--object", "brick"], "invalid choice"),
        (["--target", "0,130.5", "--pose-rate", "5000"], "at most one update per physics step"),
        (["--cycle", "material", "--array", "1x3"], "at least a 2×2"),
    ],
)
def test_usage_errors_are_one_line_exit_2(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "run", "--out", str(tmp_path), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run.json").exists()
