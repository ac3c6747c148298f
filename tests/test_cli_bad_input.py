"""Every subcommand with bad input: exactly one line on stderr and the documented exit code.

Through the real entry point: ``apps.cli.main(argv)`` in-process for the bulk (fast),
the installed console script in a subprocess for a representative set (the process's
own exit status, signals and pipes). Exit codes: ``apps.exit_codes`` / docs/cli.md.
Besides the cases the issue lists, every numeric option of every subcommand is given
``nan`` (:func:`test_every_numeric_option_refuses_nan`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from apps.cli import build_parser, main
from apps.exit_codes import (
    EXIT_FAILED,
    EXIT_PIPE_CLOSED,
    EXIT_REFUSED,
    EXIT_UNREACHABLE,
    EXIT_USAGE,
)

REPO = Path(__file__).resolve().parents[1]
TILENET = [sys.executable, "-m", "apps.cli"]
MISSING_PORT = "/dev/tilenet-does-not-exist"


def _code_out_err(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse and UsageError: SystemExit(2)
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str) -> str:
    """The single stderr line (no traceback, nothing else)."""
    assert "Traceback" not in err, err
    assert err.endswith("\n"), repr(err)
    assert err.count("\n") == 1, err
    line = err.rstrip("\n")
    assert line.startswith(("tilenet ", "tilenet:")), line
    assert ": error: " in line or ": stopped" in line, line
    assert line.split(": error: ", 1)[-1].strip(), "an empty message"
    return line


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Bad (and one good) input files, shared by the cases."""
    d = tmp_path_factory.mktemp("bad-input")
    made = {
        "not_toml": "this is = = not toml\n",
        "bad_type": 'tick = "fast"\n[runtime]\ntick_s = "soon"\n',
        "unknown_key": "no_such_setting = 3\n",
        "binary": "\udcff",
        "geometry_bad": "rows = 0\n",
        "points_empty": "title = 'no points'\n",
        "points_bad": "[[point]]\ntile = [0]\nmocap_mm = [1, 2]\n",
        "points_nan": "[[point]]\ntile = [0, 0]\nmocap_mm = [nan, 0, 0]\n",
        "calibration_bad": "{not json",
        "quick_tracker": "[runtime]\nfirst_sample_s = 0.5\n",
        "track": "not a recording\n",
        "sweep_no_task": '[sweep]\nname = "x"\n',
        "sweep_kind": '[sweep]\nname = "x"\n[[task]]\nname = "t"\nobject = "brick"\n'
        "target = [0, 0]\nstarts = [[0, 0]]\n",
        "sweep_off": '[sweep]\nname = "x"\n[[task]]\nname = "t"\nobject = "cube"\n'
        "target = [0, 0]\nstarts = [[900, 0]]\n",
        "tasks_no_target": '[[object]]\nkind = "cube"\nstart = [-130.5, 130.5]\n',
    }
    out: dict[str, Path] = {}
    for name, text in made.items():
        path = d / f"{name}.toml"
        path.write_bytes(text.encode("utf-8", "surrogateescape"))
        out[name] = path
    out["dir"] = d
    out["a_file"] = d / "not_toml.toml"
    return out


def _cases(f: dict[str, Path]) -> Iterator[tuple[list[str], int, str]]:
    """(argv, exit code, a fragment of the line) for every subcommand."""
    d, bad, typ, unknown = (
        str(f["dir"]),
        str(f["not_toml"]),
        str(f["bad_type"]),
        str(f["unknown_key"]),
    )
    binary = str(f["binary"])
    u = EXIT_USAGE
    # ---- workspace
    yield ["workspace", "--spacing", "1e308"], u, "--spacing: must be a length in (0, 10000] mm"
    yield ["workspace", "--spacing", "nan"], u, "--spacing"
    yield ["workspace", "--length", "-inf"], u, "--length"
    yield ["workspace", "--spacing", "100"], u, "spacing must exceed the end-effector width"
    yield ["workspace", "--config", d], u, "--config: not a regular file"
    yield ["workspace", "--config", bad], u, "not valid TOML"
    yield ["workspace", "--config", unknown], u, "no_such_setting"
    yield ["workspace", "--config", binary], u, "not valid TOML"
    yield ["workspace", "--out", "/dev/null/x"], u, "--out /dev/null/x: cannot create the folder"
    yield ["workspace", "--grid", "huge"], u, "--grid: invalid choice"
    # ---- discover
    yield ["discover", "--port", "sim://2x2", "--settle", "nan"], u, "--settle: must be a time"
    yield ["discover", "--port", "sim://2x2", "--settle", "-1"], u, "--settle"
    yield ["discover", "--port", "sim://2x2", "--root", "99,99"], u, "ROW and COL must be 0..63"
    yield ["discover", "--port", "sim://2x2", "--root", "1,1"], u, "give --root 0,0"
    yield ["discover", "--port", "sim://3x3", "--array", "2x2"], u, "--array 2x2 disagrees"
    yield ["discover", "--port", "sim://2x2", "--array", "0x3"], u, "array size must be"
    yield ["discover", "--port", "sim://2x2", "--timeout", "nan"], u, "--timeout"
    yield ["discover", "--port", "sim://2x2", "--reply-timeout", "-1"], u, "--reply-timeout"
    yield ["discover", "--port", "sim://2x2", "--root-yaw", "4"], u, "--root-yaw: invalid choice"
    yield ["discover", "--port", "sim://2x2", "--array", "3x3", "--root", "5,0"], u, "outside"
    yield ["discover", "--port", MISSING_PORT], EXIT_UNREACHABLE, f"cannot open {MISSING_PORT}"
    yield ["discover", "--port", "sim://axb"], u, "sim://axb"
    yield ["discover"], u, "--port"
    # ---- tile
    for i, bad_value in enumerate(("nan", "inf", "-5", "1e308")):
        pose = ["0", "0.1", "90"]
        pose[i % 3] = bad_value
        name = ("delta", "phi", "r")[i % 3]
        yield (
            ["tile", "--port", "sim://2x2", "--tile", "1,1", "pose", *pose],
            u,
            f"argument {name}:",
        )
    yield ["tile", "--port", "sim://2x2", "pose", "0", "0", "-1"], u, "r must be in [0, 500] mm"
    yield ["tile", "--port", "sim://2x2", "--tile", "9,9", "state"], u, "no tile (9, 9)"
    yield ["tile", "--port", "sim://2x2", "ping", "--count", "0"], u, "--count"
    yield ["tile", "--port", "sim://2x2", "vibrate", "--amplitude", "nan"], u, "--amplitude"
    yield ["tile", "--port", "sim://2x2", "vibrate", "--frequency", "101"], u, "--frequency"
    yield ["tile", "--port", "sim://2x2", "calibrate", "--zero", "1,2"], u, "three encoder counts"
    yield ["tile", "--port", "sim://2x2", "calibrate", "--reference", "nan,0,0"], u, "three numbers"
    yield ["tile", "--port", "sim://2x2", "calibrate", "--reversed", "1"], u, "--reversed needs"
    yield ["tile", "--port", "sim://2x2", "--tile", "0", "ping"], u, "expected ROW,COL"
    yield ["tile", "--port", "sim://2x2"], u, "required: ACTION"
    yield ["tile", "--port", MISSING_PORT, "state"], EXIT_UNREACHABLE, "cannot open"
    yield ["tile", "--port", "sim://1x1", "pose", "0", "1.5", "100"], EXIT_REFUSED, "--saturate"
    # ---- array
    yield ["array", "--port", "sim://2x2", "resume", "--tile", "5,5"], u, "no such tile"
    yield ["array", "--port", "sim://2x2", "hold", "--all", "--tile", "0,0"], u, "not both"
    yield ["array", "--port", "sim://2x2", "rest"], u, "invalid choice"
    yield ["array", "--port", MISSING_PORT, "state"], EXIT_UNREACHABLE, "cannot open"
    # ---- sim serve (every one refused before the array starts)
    yield ["sim", "serve", "--array", "2x"], u, "expected ROWSxCOLS"
    yield ["sim", "serve", "--realtime"], u, "unrecognized arguments: --realtime"
    yield ["sim", "serve", "--duration", "nan"], u, "--duration"
    yield ["sim", "serve", "--byte-error-rate", "2"], u, "--byte-error-rate"
    yield ["sim", "serve", "--baud", "-1"], u, "--baud"
    yield ["sim", "serve", "--missing", "5,5"], u, "outside the 4x4 array"
    yield ["sim", "serve", "--start", "0,0"], u, "--start needs --object"
    yield ["sim", "serve", "--object", "cube", "--start", "9999,0"], u, "cannot place"
    yield ["sim", "serve", "--object", "brick"], u, "--object: invalid choice"
    yield ["sim", "serve", "--motive-port", "0"], u, "--motive-port"
    yield ["sim"], u, "required: SIMCOMMAND"
    # ---- sim run (refused before the simulation)
    yield ["sim", "run", "--target", "0,0", "--out", "/dev/null/x"], u, "--out /dev/null/x"
    yield ["sim", "run", "--target", "nan,0"], u, "--target: expected X,Y"
    yield ["sim", "run", "--target", "0,0", "--timeout", "-1"], u, "--timeout"
    yield ["sim", "run", "--target", "0,0", "--cycles", "0"], u, "--cycles"
    yield ["sim", "run", "--target", "0,0", "--config", d], u, "--config: not a regular file"
    yield ["sim", "run", "--target", "0,0", "--config", bad], u, "not valid TOML"
    yield ["sim", "run", "--target", "0,0", "--config", typ], u, "tick_s"
    yield ["sim", "run", "--start", "900,0", "--target", "0,0"], u, "start: expected a point"
    # ---- run
    r = ["run", "--port", "sim://2x2", "--target", "0,130.5"]
    dry = [*r, "--start", "-130.5,130.5", "--dry-run", "--quiet"]
    yield [*r, "--tracker", "replay:x", "--max-time", "nan"], u, "--max-time"
    yield [*r, "--tracker", "replay:x", "--max-time", "-1"], u, "--max-time"
    yield [*dry, "--root", "9,9"], u, "give --root 0,0"
    yield [*dry, "--array", "3x3"], u, "--array 3x3 disagrees"
    yield [*dry, "--array", str(f["geometry_bad"])], u, "rows"
    yield [*dry, "--array", "nope.toml"], u, "--array must be ROWSxCOLS or an existing TOML"
    yield [*dry, "--record", "/nonexistent/dir/x.jsonl"], u, "folder '/nonexistent/dir'"
    yield [*dry, "--config", d], u, "--config: not a regular file"
    yield [*dry, "--config", bad], u, "not valid TOML"
    yield [*dry, "--config", typ], u, "tick_s"
    yield [*dry, "--calibration", str(f["dir"] / "none.json")], u, "file not found"
    yield [*dry, "--calibration", str(f["calibration_bad"])], u, "calibration"
    yield [*r, "--tracker", "ftp://x"], u, "scheme"
    yield [*r, "--tracker", "replay:/nonexistent/track.jsonl"], u, "no such recording"
    yield [*r, "--tracker", f"replay:{f['track']}"], u, "expected a JSON object"
    yield [*r], u, "--tracker is required"
    yield (
        ["run", "--port", "sim://2x2", "--target", "500,0", "--start", "0,0", "--dry-run"],
        u,
        ("off the array"),
    )
    yield [*dry, "--object-id", "-1"], u, "--object-id"
    yield ["run", "--port", MISSING_PORT, *r[3:], "--start", "0,0", "--dry-run"], 3, "cannot open"
    # ---- several objects: --object / --tasks (sim run and run)
    obj = "cube@-130.5,130.5->130.5,-130.5"
    yield ["sim", "run", "--object", "cube@1,2->3"], u, "--object: expected KIND[#ID][@X,Y]->X,Y"
    yield ["sim", "run", "--object", "cube#x@0,0->1,1"], u, "--object: expected KIND"
    yield ["sim", "run", "--object", "brick@0,0->1,1"], u, "kind: expected one of cube"
    yield ["sim", "run", "--object", "brick"], u, "--object: invalid choice: 'brick'"
    yield ["sim", "run", "--object", "cube@-130.5,130.5->900,0"], u, "off the array"
    yield ["sim", "run", "--object", obj, "--target", "0,0"], u, "--target is for one object"
    yield ["sim", "run", "--object", obj, "--object", obj], u, "share tile(s)"
    yield ["sim", "run", "--tasks", bad], u, "--tasks: invalid configuration"
    yield ["sim", "run", "--tasks", str(f["tasks_no_target"])], u, "target: Field required"
    yield ["sim", "run", "--tasks", str(f["dir"] / "none.toml")], u, "file not found"
    off = "cube@-130.5,130.5->900,0"
    yield ["run", "--port", "sim://2x2", "--object", off, "--dry-run"], u, "off the array"
    yield ["run", "--port", MISSING_PORT, "--object", obj], u, "give --array ROWSxCOLS"
    yield ["run", "--port", "sim://2x2", "--tasks", bad, "--dry-run"], u, "not valid TOML"
    # ---- sweep (refused before any run)
    sw = str(REPO / "bench" / "sweep.toml")
    yield ["sweep", str(f["dir"] / "none.toml")], u, "TASKS.toml: file not found"
    yield ["sweep", bad], u, "not valid TOML"
    yield ["sweep", unknown], u, "no_such_setting"
    yield ["sweep", str(f["sweep_no_task"])], u, "expected at least one [[task]] table"
    yield ["sweep", str(f["sweep_kind"])], u, "object: Input should be 'cube'"
    yield ["sweep", str(f["sweep_off"])], u, "run t/"
    yield ["sweep", sw, "--only", "nosuch"], u, "--only: no task 'nosuch'"
    yield ["sweep", sw, "--workers", "0"], u, "--workers"
    yield ["sweep", sw, "--out", "/dev/null/x"], u, "--out /dev/null/x: cannot create the folder"
    yield ["sweep"], u, "TASKS.toml"
    # ---- calibrate
    c = ["calibrate", "--out", str(f["dir"] / "c.json")]
    yield ["calibrate"], u, "one of the arguments --tracker --points is required"
    yield [*c, "--points", str(f["dir"] / "none.toml")], u, "file not found"
    yield [*c, "--points", bad], u, "not valid TOML"
    yield [*c, "--points", str(f["points_empty"])], u, "expected [[point]] tables"
    yield [*c, "--points", str(f["points_bad"])], u, "point 1: expected tile = [ROW, COL]"
    yield [*c, "--points", str(f["points_nan"])], u, "finite numbers"
    yield [*c, "--points", bad, "--tile", "9,9"], u, "not valid TOML"
    yield [*c, "--tracker", "natnet://127.0.0.1", "--tile", "9,9"], u, "outside the 2x2 array"
    yield [*c, "--tracker", "natnet://127.0.0.1", "--mode", "3d", "--tile", "0,0"], u, "at least 3"
    yield [*c, "--tracker", "natnet://127.0.0.1", "--max-residual", "0"], u, "--max-residual"
    yield [*c, "--tracker", "natnet://127.0.0.1", "--samples", "0"], u, "--samples"
    yield [*c, "--tracker", "natnet://127.0.0.1?calibration=x.json"], u, "drop calibration="
    yield [*c, "--tracker", "natnet://127.0.0.1", "--array", str(f["geometry_bad"])], u, "rows"
    yield [*c[:1], "--points", bad, "--out", "/nonexistent/dir/c.json"], u, "does not exist"
    # ---- conformance
    yield ["conformance", "--port", MISSING_PORT], EXIT_UNREACHABLE, f"cannot open {MISSING_PORT}"
    yield ["conformance", "--port", "sim://2x2", "--timeout", "nan"], u, "--timeout"
    yield ["conformance", "--port", "sim://2x2", "--time-scale", "0"], u, "--time-scale"
    yield ["conformance", "--port", "sim://2x2", "-k", "no.such.case"], u, "no case matches"
    yield ["conformance"], u, "--port URL is required"
    yield ["conformance", "--port", "sim://2x2", "--root", "1,2,7"], u, "YAW is in quarter turns"
    yield ["conformance", "--port", "sim://2x2", "--junit", f"{f['a_file']}/x.xml"], u, "a file"
    # ---- the command itself
    yield ["nosuch"], u, "invalid choice"
    yield ["discover", "--port", "sim://2x2", "--bogus"], u, "unrecognized arguments"


def _ids() -> list[str]:
    fake = {
        k: Path(f"/{k}")
        for k in (
            "dir",
            "not_toml",
            "bad_type",
            "unknown_key",
            "binary",
            "geometry_bad",
            "points_empty",
            "points_bad",
            "points_nan",
            "calibration_bad",
            "quick_tracker",
            "track",
            "sweep_no_task",
            "sweep_kind",
            "sweep_off",
            "tasks_no_target",
            "a_file",
        )
    }
    return [" ".join(a[:4]) + f"…{i}" for i, (a, _, _) in enumerate(_cases(fake))]


@pytest.mark.parametrize("index", range(len(_ids())), ids=_ids())
def test_bad_input_is_one_line_and_the_documented_code(
    index: int, files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    argv, expected, fragment = list(_cases(files))[index]
    code, out, err = _code_out_err(argv, capsys)
    line = _one_line(err)
    assert code == expected, line
    assert fragment in line, line
    if expected == EXIT_USAGE:
        assert out == "", out  # refused before any work: nothing on stdout


def _is_numeric_type(kind: object) -> bool:
    """A type made by ``apps.values.number``, ``integer`` or ``wire_value``."""
    qualname = getattr(kind, "__qualname__", "")
    return getattr(kind, "__module__", "") == "apps.values" and qualname.startswith(
        ("number.", "integer.", "wire_value.")
    )


def _numeric_options() -> Iterator[tuple[list[str], str]]:
    """(path of subcommands, option) for every option parsed by an ``apps.values`` number."""

    def walk(parser: argparse.ArgumentParser, path: list[str]) -> Iterator[tuple[list[str], str]]:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from walk(sub, [*path, name])
            elif action.option_strings and _is_numeric_type(action.type):
                yield path, action.option_strings[-1]

    yield from walk(build_parser(), [])


NUMERIC = list(_numeric_options())


def test_the_sweep_sees_every_subcommand() -> None:
    commands = {" ".join(path[:2]) if path[0] == "sim" else path[0] for path, _ in NUMERIC}
    assert commands >= {
        "workspace",
        "discover",
        "tile",
        "array",
        "sim serve",
        "sim run",
        "run",
        "calibrate",
        "conformance",
    }
    assert len(NUMERIC) >= 30


@pytest.mark.parametrize(
    ("path", "option"), NUMERIC, ids=[f"{' '.join(p)} {o}" for p, o in NUMERIC]
)
@pytest.mark.parametrize("value", ["nan", "inf", "x"])
def test_every_numeric_option_refuses_nonsense(
    path: list[str], option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Type errors are raised as the option is read, before required options are missed.
    code, out, err = _code_out_err([*path, option, value], capsys)
    line = _one_line(err)
    assert code == EXIT_USAGE
    assert f"argument {option}" in line
    assert repr(value) in line
    assert out == ""


def test_no_motive_says_what_is_missing(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    # Issue 12: this printed "tilenet run: error: " with nothing after it (exit 3).
    argv = [
        "run",
        "--port",
        "sim://2x2",
        "--tracker",
        "natnet://127.0.0.1:1",
        "--object-id",
        "1",
        "--target",
        "0,0",
        "--dry-run",
        "--quiet",
        "--config",
        str(files["quick_tracker"]),
    ]
    code, _, err = _code_out_err(argv, capsys)
    lines = [ln for ln in err.splitlines() if ln.startswith("tilenet run")]
    assert code == EXIT_UNREACHABLE
    assert len(lines) == 1
    assert "no sample of rigid body 1 from natnet://127.0.0.1:1 within 0.5 s" in lines[0]
    assert "Traceback" not in err


def test_a_poor_calibration_fit_is_not_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    points = tmp_path / "p.toml"
    points.write_text(
        "[[point]]\ntile = [0, 0]\nmocap_mm = [0, 0, 0]\n"
        "[[point]]\ntile = [0, 1]\nmocap_mm = [261, 0, 0]\n"
        "[[point]]\ntile = [1, 0]\nmocap_mm = [0, -400, 0]\n"  # 139 mm off
    )
    out_file = tmp_path / "c.json"
    code, out, err = _code_out_err(
        ["calibrate", "--points", str(points), "--out", str(out_file)], capsys
    )
    assert code == EXIT_FAILED
    assert err == ""
    assert "not written: rms" in out
    assert not out_file.exists()


# --------------------------------------------------------------------------- subprocess


def _tilenet(*argv: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*TILENET, *argv], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    ("argv", "code", "fragment"),
    [
        (["tile", "--port", "sim://2x2", "--tile", "1,1", "pose", "nan", "0", "90"], 2, "δ must"),
        (["tile", "--port", "sim://2x2", "--tile", "1,1", "pose", "0", "0", "1e308"], 2, "r must"),
        (["conformance", "--port", "/dev/does-not-exist"], 3, "cannot open /dev/does-not-exist"),
        (["run", "--port", "sim://2x2", "--target", "0,0", "--max-time", "nan"], 2, "--max-time"),
        (["sim", "serve", "--realtime"], 2, "--realtime"),
        (["discover", "--port", "sim://2x2", "--root", "99,99"], 2, "--root"),
    ],
)
def test_the_installed_entry_point_gives_one_line(
    argv: list[str], code: int, fragment: str
) -> None:
    done = _tilenet(*argv)
    line = _one_line(done.stderr)
    assert done.returncode == code, line
    assert fragment in line


def test_a_closed_stdout_is_quiet_and_141() -> None:
    # `tilenet discover … | head -1` raised BrokenPipeError.
    proc = subprocess.Popen(
        [*TILENET, "discover", "--port", "sim://8x8", "--json"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith("{")
    proc.stdout.close()  # as head does after its line
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_PIPE_CLOSED
    assert err == ""


def test_json_output_is_still_whole_when_read(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _code_out_err(["discover", "--port", "sim://2x2", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["complete"] is True


def test_mcap_without_the_extra_is_refused_before_the_array_is_opened(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib.util

    if importlib.util.find_spec("mcap") is not None:
        pytest.skip("the mcap extra is installed here")
    from tilenet.tracking import TrackRecorder, TrackSample

    track = tmp_path / "t.jsonl"
    with TrackRecorder(track) as w:
        w.write(TrackSample(0.0, 0.0, 0.0, 25.0))
    argv = ["run", "--port", MISSING_PORT, "--target", "0,0", "--tracker", f"replay:{track}"]
    code, _, err = _code_out_err([*argv, "--record", str(tmp_path / "x.mcap")], capsys)
    line = _one_line(err)
    assert code == EXIT_USAGE  # not 3: the missing port was never opened
    assert "--record *.mcap needs the mcap extra" in line


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--port", "sim://2x2", "--start", "-130.5,130.5", "--target", "130.5,-130.5"],
        ["run", "--port", "sim://2x2", "--start", "-130.5,-130.5", "--target", "-1e2,1.3e2"],
    ],
)
def test_negative_values_need_no_equals(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _code_out_err([*argv, "--dry-run", "--quiet"], capsys)
    assert code == 0, err
    assert "dry run OK" in out


def test_a_negative_pose_needs_no_equals(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _code_out_err(
        ["tile", "--port", "sim://1x1", "pose", "-1.2", "0.2", "100", "--wait"], capsys
    )
    assert code == 0, err
    assert out.startswith("pose taken by (0, 0): δ -1.2000 rad")
