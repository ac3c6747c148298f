"""The suite through the pty bridge: ``tilenet sim serve`` in real time, our serial Link on the pty.

This is the path a hardware run takes (the same SerialLink opened by device path);
the endpoint only differs in being a virtual array in another process.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import Outcome, run_suite_sync, select_cases


def serve(array: str) -> Iterator[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "apps.cli", "sim", "serve", "--array", array, "--duration", "300"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        yield path
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture
def pty_2x2() -> Iterator[str]:
    yield from serve("2x2")


@pytest.fixture
def pty_4x4() -> Iterator[str]:
    yield from serve("4x4")


def test_wire_cases_pass_through_the_pty_bridge(pty_2x2: str) -> None:
    cases = select_cases(["framing.*", "messages.*", "header.*", "forwarding.farthest"])
    suite = run_suite_sync(SuiteOptions(pty_2x2, grid=(2, 2)), cases)
    assert not suite.virtual_time
    assert suite.shape == (2, 2)
    bad = {r.case.id: r.message for r in suite.results if r.outcome is not Outcome.PASSED}
    assert not bad
    assert len(suite.results) == len(cases)


@pytest.mark.slow
def test_whole_suite_passes_through_the_pty_bridge_on_4x4(pty_4x4: str) -> None:
    suite = run_suite_sync(SuiteOptions(pty_4x4, grid=(4, 4)))
    bad = {r.case.id: r.message for r in suite.results if r.outcome is not Outcome.PASSED}
    assert not bad
    assert suite.shape == (4, 4)
