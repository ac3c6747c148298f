"""The viewer's command-line paths: ``tilenet view``, and the viewer options of ``sim run``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from apps.cli import main


def _recording(path: Path) -> Path:
    """A small JSON-lines run recording as the coordinator writes one (2×2)."""
    lines = [
        {
            "kind": "header",
            "format": "tilenet-run",
            "version": 1,
            "rows": 2,
            "cols": 2,
            "target": [150.5, -110.5],
        },
        {
            "kind": "event",
            "t": 1.0,
            "event": "region_entered",
            "region": "TILE(0,0)",
            "previous": None,
            "replanned": False,
            "reason": "start",
            "path": ["TILE(0,0)", "INTER_TILE((0,0),(0,1))", "TILE(0,1)"],
        },
    ]
    for k in range(40):
        t = 1.0 + 0.1 * k
        lines.append(
            {"kind": "track", "t": t, "x": -130.5 + 5 * k, "y": 130.5, "z": 120.0, "valid": True}
        )
        lines.append(
            {
                "kind": "state",
                "t": t,
                "phase": "MOVING",
                "region": "TILE(0,0)",
                "next": "INTER_TILE((0,0),(0,1))",
            }
        )
    path.write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    return path


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str], match: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert match in err[0]


def test_view_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = _recording(tmp_path / "run.jsonl")
    _fails(["view", str(tmp_path / "none.jsonl")], capsys, "no such file")
    (tmp_path / "junk.jsonl").write_text("hello\n")
    _fails(
        ["view", str(tmp_path / "junk.jsonl"), "--no-serve", "--animate", str(tmp_path / "a.gif")],
        capsys,
        "junk.jsonl:1: not JSON",
    )
    _fails(["view", str(rec), "--fps", "0"], capsys, "--fps must be > 0")
    _fails(["view", str(rec), "--save", str(tmp_path / "x.txt")], capsys, "--save must end in .rrd")
    _fails(
        ["view", str(rec), "--no-serve", "--animate", str(tmp_path / "a.png")],
        capsys,
        ".gif or .mp4",
    )
    _fails(["view", str(rec), "--port", "9000", "--grpc-port", "9000"], capsys, "must differ")
    _fails(["view", str(rec), "--animate", str(tmp_path / "no" / "a.gif")], capsys, "no folder")
    _fails(["view", str(rec), "--no-serve"], capsys, "nothing to do")


def test_view_animates_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from PIL import Image

    rec = _recording(tmp_path / "run.jsonl")
    gif = tmp_path / "run.gif"
    assert (
        main(
            [
                "view",
                str(rec),
                "--no-serve",
                "--animate",
                str(gif),
                "--fps",
                "4",
                "--anim-speed",
                "1",
            ]
        )
        == 0
    )
    with Image.open(gif) as img:
        # 3.9 s of records at 4 frames per run second, plus the closing frame.
        assert img.n_frames >= 15
    assert f"wrote {gif}" in capsys.readouterr().err


def test_view_draws_a_still(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np
    from PIL import Image

    rec = _recording(tmp_path / "run.jsonl")
    _fails(["view", str(rec), "--frame", str(tmp_path / "a.jpg")], capsys, "must end in .png")
    _fails(["view", str(rec), "--frame", "a.png", "--frame-at", "-1"], capsys, ">= 0 s")
    _fails(["view", str(rec), "--frame-at", "1"], capsys, "needs --frame")
    end, early = tmp_path / "end.png", tmp_path / "early.png"
    assert main(["view", str(rec), "--no-serve", "--frame", str(end)]) == 0
    assert f"wrote {end}" in capsys.readouterr().err
    argv = ["view", str(rec), "--no-serve", "--frame", str(early), "--frame-at", "0.5"]
    assert main(argv) == 0
    with Image.open(end) as a, Image.open(early) as b:
        assert a.size == b.size == (800, 450)  # 8 × 4.5 in at 100 dpi
        pa, pb = np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB"))
    # The cube moved 5 mm a record for 3.9 s: the end shows a longer trail and curve.
    assert (pa != pb).any(axis=-1).mean() > 0.001


def test_sim_run_view_options_are_checked_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim"
    _fails(
        ["sim", "run", "--target", "0,0", "--speed", "2", "--out", str(out)], capsys, "give --view"
    )
    _fails(
        ["sim", "run", "--target", "0,0", "--animate", "x.bmp", "--out", str(out)],
        capsys,
        ".gif or .mp4",
    )
    _fails(
        ["sim", "run", "--target", "0,0", "--realtime", "--speed", "2", "--view-record"],
        capsys,
        "drop --realtime",
    )
    _fails(
        ["sim", "run", "--target", "0,0", "--view-record", "--speed", "-1"],
        capsys,
        "--speed must be >= 0",
    )
    assert not out.exists()  # nothing ran


def test_sim_run_view_record_puts_the_view_in_the_recording(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    code = main(
        [
            "sim",
            "run",
            "--array",
            "2x2",
            "--object",
            "cube",
            "--start=-130.5,130.5",
            "--target",
            "130.5,130.5",
            "--timeout",
            "1.5",
            "--view-record",
            "--no-figure",
            "--out",
            str(out),
        ]
    )
    assert code in (0, 1)
    kinds = [json.loads(line)["kind"] for line in (out / "run.jsonl").read_text().splitlines()]
    assert kinds.count("scene") == 1
    assert kinds.count("plates") >= 140  # 1.5 s at 100 Hz
    assert kinds.count("objects") >= 170  # 1.5 s at 120 Hz
    assert "sheet" in kinds
    assert "link" in kinds
