"""``tilenet check``: the bring-up checklist over a real pty against ``tilenet sim serve`` —
a healthy array passes (twice, without restarting it), an injected stall is caught."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_served import ServedArray, tilenet

from apps.check_cmd import report_markdown
from apps.check_steps import CheckItem
from apps.cli import main

CHECKS = ["faults", "encoder directions", "joint limits", "calibration", "watchdog", "e-stop"]


def _lines(stdout: str) -> list[str]:
    return [ln for ln in stdout.splitlines() if ln[:4] in ("PASS", "FAIL", "SKIP")]


def test_a_healthy_tile_passes_every_check_twice_and_writes_the_report(tmp_path: Path) -> None:
    report = tmp_path / "tile.json"
    with ServedArray("--array", "1x1", "--duration", "600") as served:
        port = served.port
        calibrate = tilenet("tile", "--port", port, "calibrate", "--zero", "0,0,0")
        first = tilenet("check", "--port", port, "--report", str(report), timeout=300)
        again = tilenet("check", "--port", port, timeout=300)
        state = tilenet("tile", "--port", port, "state")
    assert calibrate.returncode == 0, calibrate.stderr
    assert first.returncode == 0, first.stdout + first.stderr
    lines = _lines(first.stdout)
    assert [ln.split("  ")[0] for ln in lines] == ["PASS"] * 7, first.stdout
    assert "links" in lines[0]
    assert "1 of 1 tiles answered" in lines[0]
    assert first.stdout.splitlines()[-1] == "7 passed, 0 failed, 0 skipped"
    doc = json.loads(report.read_text())
    assert doc["result"] == "pass"
    assert doc["port"] == port
    assert [i["check"] for i in doc["items"]] == ["links", *CHECKS]
    assert all(i["outcome"] == "pass" and i["scope"] in ("array", "(0, 0)") for i in doc["items"])
    # Second run on the same served array, no restart: the same verdicts.
    assert again.returncode == 0, again.stdout + again.stderr
    assert again.stdout.splitlines()[-1] == "7 passed, 0 failed, 0 skipped"
    # Left unlatched and holding, not at a limit.
    assert "faults none" in state.stdout, state.stdout


def test_an_injected_stall_fails_that_tile_only(tmp_path: Path) -> None:
    report = tmp_path / "array.md"
    with ServedArray(
        "--array", "2x2", "--inject-fault", "1,1:2=stall", "--duration", "600"
    ) as served:
        done = tilenet("check", "--port", served.port, "--report", str(report), timeout=400)
    assert done.returncode == 1, done.stdout + done.stderr
    lines = _lines(done.stdout)
    failed = [ln for ln in lines if ln.startswith("FAIL")]
    assert failed, done.stdout
    assert all("(1, 1)" in ln for ln in failed), failed
    directions = next(ln for ln in failed if "encoder directions" in ln)
    assert "leg 3 moved +0.0000" in directions or "leg 3 moved -0.0000" in directions
    # The other tiles pass their direction probes.
    for tile in ("(0, 0)", "(0, 1)", "(1, 0)"):
        line = next(ln for ln in lines if tile in ln and "encoder directions" in ln)
        assert line.startswith("PASS"), line
    text = report.read_text()
    assert "Result: **FAIL**" in text
    assert "| FAIL | (1, 1) | encoder directions |" in text


def test_a_report_of_another_kind_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["check", "--port", "sim://1x1", "--report", str(tmp_path / "r.txt")])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err.count("\n") == 1
    assert "expected a .json or .md file name" in err


def test_the_markdown_report_escapes_table_bars() -> None:
    text = report_markdown("p", [CheckItem("links", "array", False, "a | b")])
    assert "| FAIL | array | links | a \\| b |" in text
    assert "Result: **FAIL**" in text


def test_check_waits_longer_than_one_command_by_default() -> None:
    """``check`` moves every tile: its ``--timeout`` defaults to 600 s, the other port
    commands' to 30 s (``add_port_options(timeout_s=...)``)."""
    from apps.check_cmd import CHECK_TIMEOUT_S
    from apps.cli import build_parser

    parser = build_parser()
    assert CHECK_TIMEOUT_S == 600.0
    assert parser.parse_args(["check", "--port", "sim://1x1"]).timeout == CHECK_TIMEOUT_S
    assert parser.parse_args(["discover", "--port", "sim://1x1"]).timeout == 30.0
