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


#: Two cubes swapping tiles along the top row of the 2x2: head-on on the direct route.
SWAP = ("cube@-130.5,130.5->130.5,130.5", "cube@130.5,130.5->-130.5,130.5")


@pytest.mark.parametrize("broken", [False, True], ids=["coordinated", "reservations-broken"])
def test_a_reservation_failure_shows_as_a_collision(
    broken: bool,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two objects swapping places head-on. Coordinated, one goes round by the
    other row: no contact, no tile held by both. With the coordination broken —
    each object planned alone (its shortest route, blind to the other) and every
    move granted whoever holds the tiles — they meet in the strip, and the record
    shows it as tiles held by both and as object–object contacts (the physics'
    contact model), never as two objects passing through each other."""
    import tilenet.coordinator.fleet as fleet
    from tilenet.control.commands import compose
    from tilenet.cooperative import Agent, CooperativePlan, plan_cooperative
    from tilenet.coordinator.reservations import Decision, Reservations

    def each_alone(agents: list[Agent], **_: object) -> CooperativePlan:
        paths = {a.object_id: plan_cooperative([a]).paths[a.object_id] for a in agents}
        return CooperativePlan(paths, tuple(paths), 1)

    def grant_everything(
        self: Reservations, obj: int, current: object, nxt: object, tiles: frozenset[object]
    ) -> Decision:
        return Decision(True, tiles)  # type: ignore[arg-type]

    def first_wins(
        shape: tuple[int, int], parts: list[tuple[object, object]], **kw: object
    ) -> object:
        # compose refuses a tile given twice; without reservations, the first object's wins.
        claimed: set[object] = set()
        kept = []
        for cmds, tiles in parts:
            mine = [t for t in tiles if t not in claimed]  # type: ignore[attr-defined]
            claimed.update(mine)
            kept.append((cmds, mine))
        return compose(shape, kept, **kw)  # type: ignore[arg-type]

    if broken:
        monkeypatch.setattr(fleet, "compose", first_wins)
        monkeypatch.setattr(fleet, "plan_cooperative", each_alone)
        monkeypatch.setattr(Reservations, "_decide", grant_everything)
    out = tmp_path / "sim"
    argv = ["sim", "run", "--array", "2x2", "--object", SWAP[0], "--object", SWAP[1]]
    rc = main([*argv, "--timeout", "40", "--seed", "1", "--json", "--out", str(out), "--no-figure"])
    captured = capsys.readouterr()
    assert rc in (0, 1), captured.err
    printed = json.loads(captured.out)
    lines = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines()]
    radii = {1: object_spec("cube").contact_radius, 2: object_spec("cube").contact_radius}
    checks = check_record(lines, radii)
    assert checks.contacts == printed["checks"]["contacts"]
    assert checks.min_centre_mm is not None
    # Touching means the bounding circles met, never that the centres crossed.
    assert checks.min_centre_mm >= 2 * object_spec("cube").contact_radius - 5.0
    if not broken:
        assert printed["outcome"]["reached"] == 2
        assert checks.contacts == 0
        assert checks.to_dict()["held_overlaps"] == 0
        assert checks.min_gap_mm is not None
        assert checks.min_gap_mm > 0
        return
    assert checks.contacts >= 1
    assert checks.to_dict()["held_overlaps"] >= 1  # both objects held a tile at once
    assert any(ln["kind"] == "object_contact" for ln in lines)
