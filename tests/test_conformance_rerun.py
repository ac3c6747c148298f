"""The suite run twice in a row against the same running endpoint (issue 9: a bench
firmware is not power-cycled between runs), and learning the array's shape.

In-process: two suite runs against one virtual array (virtual time), the second
starting from whatever the first left (enumerated, watchdog armed then resumed).
Over a real pty (slow): ``tilenet conformance --port PTY`` — no ``--grid`` — twice
against one ``tilenet sim serve --array RxC`` process, exactly the README's command.
"""

from __future__ import annotations

import re

import pytest

from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import Outcome, SuiteResult, run_suite, select_cases
from firmware_proto.link.base import Link
from sim.virtual_array import VirtualArray, run_virtual
from tests.cli_served import ServedArray, tilenet


class _Borrowed(Link):
    """The host end of a virtual array, lent to one suite run: closing it is a no-op."""

    def __init__(self, inner: Link) -> None:
        self.inner = inner
        self.url = inner.url

    async def send(self, frame: bytes) -> None:
        await self.inner.send(frame)

    async def receive(self) -> bytes:
        return await self.inner.receive()

    async def close(self) -> None:
        return None

    @property
    def is_open(self) -> bool:
        return self.inner.is_open


def _failures(suite: SuiteResult) -> dict[str, str]:
    return {r.case.id: r.message for r in suite.results if r.outcome is not Outcome.PASSED}


def _twice(
    rows: int, cols: int, patterns: list[str], grid: tuple[int, int] | None = None
) -> list[SuiteResult]:
    async def scenario() -> list[SuiteResult]:
        async with VirtualArray(rows, cols) as va:

            async def opener() -> Link:
                return _Borrowed(va.host)

            options = SuiteOptions("virtual", opener=opener, grid=grid)
            cases = select_cases(patterns)
            return [await run_suite(options, cases), await run_suite(options, cases)]

    return run_virtual(scenario)


def test_second_run_against_the_same_array_passes() -> None:
    # The cases the issue saw fail on a second run, and the watchdog case that arms
    # the watchdog at the end of the first (then the tiles are left un-fed).
    first, second = _twice(
        2,
        2,
        [
            "enumeration.topology",
            "motion.set_pose",
            "stage_commit.broadcast",
            "state.stream",
            "states.heartbeat_loss",
        ],
    )
    assert first.ok, _failures(first)
    assert second.ok, _failures(second)
    assert first.shape == second.shape == (2, 2)
    assert len(second.results) == 5


def test_shape_is_learned_and_a_wrong_grid_is_a_clear_setup_error() -> None:
    run, again = _twice(2, 3, ["state.stream"])
    assert run.ok, _failures(run)
    assert again.ok, _failures(again)
    assert run.shape == (2, 3)
    wrong, _ = _twice(2, 3, ["state.stream"], grid=(4, 4))
    assert [r.outcome for r in wrong.results] == [Outcome.ERROR]
    assert "expected a 4×4 array, enumeration found 2×3" in wrong.results[0].message


_SUMMARY = re.compile(r"(\d+) passed, (\d+) failed, (\d+) errors, (\d+) skipped on a (\d+)×(\d+)")


@pytest.mark.slow
@pytest.mark.parametrize("array", ["1x1", "2x2", "4x4"])
def test_readme_command_passes_twice_against_one_served_array(array: str) -> None:
    rows, cols = (int(n) for n in array.split("x"))
    with ServedArray("--array", array) as served:
        for run in (1, 2):
            done = tilenet("conformance", "--port", served.port, timeout=300.0)
            assert done.returncode == 0, f"run {run}:\n{done.stdout}\n{done.stderr}"
            summary = _SUMMARY.search(done.stdout)
            assert summary is not None, done.stdout
            passed, failed, errors, _skipped, r, c = (int(g) for g in summary.groups())
            assert (failed, errors) == (0, 0)
            assert (r, c) == (rows, cols)  # learned from enumeration, never told
            assert passed > 0
