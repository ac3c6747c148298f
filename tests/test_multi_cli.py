"""Several objects through the command line: ``tilenet sim run --object`` /
``--tasks``, ``tilenet run`` with several objects, and their usage errors (one
line, exit 2), and one whole several-object run checked from its record."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from apps.cli import main
from sim.multi_checks import check_record
from sim.physics import object_spec

A = "cube@-130.5,130.5->130.5,-130.5"
B = "cube@130.5,-130.5->-130.5,130.5"


def usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    return err


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "tasks.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--object", "cube@1,2->3"], "expected KIND[#ID][@X,Y]->X,Y"),
        (["--object", "brick"], "invalid choice"),
        (["--object", "brick@0,130.5->0,-130.5"], "object 1 kind: expected one of cube"),
        (["--object", A, "--start", "1,2"], "--start is for one object"),
        (["--object", A, "--object", A], "share tile(s)"),
        (["--object", "cube@900,0->0,0"], "off the array"),
        (
            ["--object", "cube#3@-130.5,130.5->0,0", "--object", "puck#3@130.5,-130.5->0,0"],
            "unique",
        ),
        (["--object", "cube->130.5,130.5"], "a start point is needed"),
        (["--tasks", "/nonexistent/tasks.toml"], "file not found"),
    ],
)
def test_bad_objects_for_sim_run_are_one_line_exit_2(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = usage_error(["sim", "run", "--out", str(tmp_path), *extra], capsys)
    assert message in err
    assert not (tmp_path / "run.json").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("mode = 'parallel'\n", "expected at least one [[object]] table"),
        ("[[object]]\nkind = 'cube'\n", "target"),
        ("[[object]]\nkind = 'cube'\ntarget = [0, 0]\nstart = 'x'\n", "start"),
        ("[[object]]\nkind = 'cube'\ntarget = [0, 0]\nspeed = 3\n", "speed"),
        ("mode = 'fast'\n[[object]]\nkind = 'cube'\ntarget = [0, 0]\n", "mode"),
        ("[[object\n", "not valid TOML"),
    ],
)
def test_bad_task_files_are_one_line_exit_2(
    text: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tasks = write(tmp_path, text)
    err = usage_error(["sim", "run", "--out", str(tmp_path), "--tasks", str(tasks)], capsys)
    assert message in err
    err = usage_error(["run", "--port", "sim://2x2", "--tasks", str(tasks), "--dry-run"], capsys)
    assert message in err


def test_tilenet_run_needs_a_target_or_objects(capsys: pytest.CaptureFixture[str]) -> None:
    err = usage_error(["run", "--port", "sim://2x2"], capsys)
    assert "give --target" in err
    err = usage_error(["run", "--port", "sim://2x2", "--object", A], capsys)
    assert "--tracker is required" in err


def test_tilenet_run_dry_run_prints_the_cooperative_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tasks = write(
        tmp_path,
        "[[object]]\nid = 4\nkind = 'cube'\nstart = [-130.5, 130.5]\ntarget = [130.5, -130.5]\n",
    )
    rc = main(
        ["run", "--port", "sim://2x2", "--tasks", str(tasks), "--object", B, "--dry-run", "--json"]
    )
    report = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert sorted(report["paths"]) == ["1", "4"]  # the --object got the smallest free id
    assert report["paths"]["4"]["path"][0] == "TILE(0,0)"
    assert report["paths"]["1"]["path"][-1] == "TILE(0,0)"
    assert report["unplanned"] == {}


def test_two_objects_in_the_closed_loop_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim"
    argv = ["sim", "run", "--array", "2x2", "--object", A, "--object", B, "--timeout", "40"]
    rc = main([*argv, "--seed", "1", "--json", "--out", str(out)])
    printed = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert printed["outcome"]["reached"] == 2
    assert [o["object"] for o in printed["objects"]] == [1, 2]
    assert printed["checks"]["served_overlaps"] == 0
    assert printed["checks"]["contacts"] == 0
    assert printed["outcome"]["makespan_s"] < 40
    # The checks read back from the record on disk agree with the run's own.
    lines = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines()]
    radii = {1: object_spec("cube").contact_radius, 2: object_spec("cube").contact_radius}
    again = check_record(lines, radii)
    assert again.served_overlaps == 0
    assert again.contacts == 0
    assert again.min_gap_mm == pytest.approx(printed["checks"]["min_gap_mm"])
    assert again.min_gap_mm is not None
    assert again.min_gap_mm > 0
    serving = [ln for ln in lines if ln["kind"] == "serving"]
    assert {ln["object"] for ln in serving} == {1, 2}
    phases = [ln for ln in lines if ln.get("event") == "phase"]
    assert {ln["object"] for ln in phases} == {1, 2}
    assert any(ln.get("event") == "cooperative_plan" for ln in lines)
    assert (out / "trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
