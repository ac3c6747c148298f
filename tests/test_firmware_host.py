"""The C host build as a user runs it: ``tilenet-fw-host`` behind a pty, judged by
``tilenet conformance --port PTY`` as the README writes it (no --grid), twice against
the same running process, on 1×1, 2×2 and 4×4 (slow suite); its own
command line (one-line errors, clean stop on SIGTERM and --duration)."""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from firmware_build import build

from firmware_proto.conformance.runner import all_cases


@contextmanager
def host_array(grid: str, *extra: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """Start the C array program; yield (process, pty path); stop it with SIGTERM."""
    exe = build("host") / "tilenet-fw-host"
    proc = subprocess.Popen(
        [str(exe), "--array", grid, "--duration", "600", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), path
        yield proc, path
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


def _conformance(path: str) -> subprocess.CompletedProcess[str]:
    """The README's command as written: no --grid, the suite learns the shape itself."""
    return subprocess.run(
        [sys.executable, "-m", "apps.cli", "conformance", "--port", path],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


#: Cases a healthy endpoint skips by its shape, beyond the multi-tile cases on a 1×1:
#: the look-ahead case needs two columns east of the root and a row below it.
_SHAPE_SKIPS = {"2x2": {"forwarding.look_ahead"}, "4x4": set[str]()}


def _passes_twice(grid: str) -> None:
    """Two suite runs against one running array program (a bench is not power-cycled).

    Every case passes but those the shape rules out: on a 1×1 exactly the multi-tile
    cases, on 2×2 the look-ahead case, on 4×4 none.
    """
    rows, cols = (int(x) for x in grid.split("x"))
    multi = {c.id for c in all_cases() if c.multi_tile}
    skips = multi if rows * cols == 1 else _SHAPE_SKIPS[grid]
    with host_array(grid) as (proc, path):
        for attempt in (1, 2):
            run = _conformance(path)
            assert run.returncode == 0, (attempt, run.stdout + run.stderr)
            last = run.stdout.strip().splitlines()[-1]
            want = f"0 failed, 0 errors, {len(skips)} skipped on a {rows}×{cols} endpoint"
            assert want in last, (attempt, last)
            skipped = {line.split()[2] for line in run.stdout.splitlines() if line[:4] == "SKIP"}
            assert skipped == skips, attempt
            assert "FAIL" not in run.stdout, attempt
            assert proc.poll() is None, attempt  # the same process serves the second run
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0
    assert f"{rows * cols} tile(s) closed energised, holding" in err


@pytest.mark.slow
def test_conformance_suite_passes_twice_against_the_c_host_build_on_1x1() -> None:
    _passes_twice("1x1")


@pytest.mark.slow
def test_conformance_suite_passes_twice_against_the_c_host_build_on_2x2() -> None:
    _passes_twice("2x2")


@pytest.mark.slow
def test_conformance_suite_passes_twice_against_the_c_host_build_on_4x4() -> None:
    _passes_twice("4x4")


def test_host_prints_the_pty_path_and_stops_after_duration(tmp_path: Path) -> None:
    exe = build("host") / "tilenet-fw-host"
    link = tmp_path / "tile0"
    run = subprocess.run(
        [str(exe), "--array", "1x2", "--duration", "0.3", "--link", str(link)],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    (path,) = run.stdout.splitlines()
    assert path.startswith("/dev/pts/")
    assert "1x2 array of C tile cores on " + path in run.stderr
    assert "2 tile(s) closed energised, holding" in run.stderr
    assert not link.exists()  # removed on exit


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--array", "0x3"], "--array must be RxC"),
        (["--array", "4by4"], "--array must be RxC"),
        (["--baud", "fast"], "--baud must be a number"),
        (["--duration", "-1"], "--duration must be a number of seconds > 0"),
        (["--frobnicate"], "unknown or incomplete argument '--frobnicate'"),
    ],
)
def test_host_rejects_bad_arguments_with_one_line(args: list[str], message: str) -> None:
    exe = build("host") / "tilenet-fw-host"
    run = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=10)
    assert run.returncode == 2
    assert run.stdout == ""
    first = run.stderr.splitlines()[0]
    assert first.startswith("tilenet-fw-host: error: ")
    assert message in first
