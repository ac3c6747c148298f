"""Build helpers for the firmware C tests: make targets under out/firmware, skip without cc."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
OUT = ROOT / "out" / "firmware"


def c_compiler() -> str | None:
    """The C compiler make would use (``$CC`` or ``cc``), or None if it is not installed."""
    return shutil.which(os.environ.get("CC", "cc"))


def build(*targets: str) -> Path:
    """``make -C firmware <targets>``; skips the calling test when no C compiler exists.

    Returns the output directory. A build failure fails the test with make's output.
    """
    if c_compiler() is None:
        pytest.skip("no C compiler (cc or $CC) on PATH: the firmware C tests need one")
    proc = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), f"OUT={OUT}", *targets],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        pytest.fail(f"make {' '.join(targets)} failed:\n{proc.stdout}\n{proc.stderr}")
    return OUT


def run_lines(tool: Path, lines: list[str], timeout: float = 120.0) -> list[str]:
    """Feed ``lines`` to a line-oriented C tool; its output lines."""
    proc = subprocess.run(
        [str(tool)],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        timeout=timeout,
        check=True,
    )
    return proc.stdout.splitlines()
