"""``apps.progress``: plain lines off a terminal, a bar on one, nothing when disabled."""

from __future__ import annotations

import io

from apps.progress import progress, progress_task


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_one_per_tenth_and_items_unchanged() -> None:
    out = io.StringIO()
    items = list(progress(range(23), label="cases", stream=out))
    assert items == list(range(23))
    lines = out.getvalue().splitlines()
    # 23 items: a line each time another tenth is passed (3, 5, 7, 10, ...), the last at 23/23.
    assert len(lines) == 10
    assert lines[0] == "cases: 3/23 (13 %)"
    assert lines[-1] == "cases: 23/23 (100 %)"


def test_plain_lines_without_a_total_every_n_items() -> None:
    out = io.StringIO()
    assert sum(progress(iter(range(25)), label="runs", stream=out, every=10)) == 300
    assert out.getvalue().splitlines() == ["runs: 10", "runs: 20"]


def test_fractions_print_percent() -> None:
    out = io.StringIO()
    with progress_task("sweep", 1.0, stream=out) as task:
        for k in range(1, 5):
            task.update(k / 4)
    assert out.getvalue().splitlines() == [
        "sweep: 25 %",
        "sweep: 50 %",
        "sweep: 75 %",
        "sweep: 100 %",
    ]


def test_plain_false_and_disabled_print_nothing() -> None:
    out = io.StringIO()
    assert list(progress(range(5), label="x", stream=out, plain=False)) == list(range(5))
    assert list(progress(range(5), label="x", stream=_Terminal(), enabled=False)) == list(range(5))
    assert out.getvalue() == ""


def test_a_terminal_gets_a_bar_that_is_removed_at_the_end() -> None:
    out = _Terminal()
    assert list(progress(range(4), label="conformance", stream=out)) == list(range(4))
    text = out.getvalue()
    assert "conformance" in text  # drawn while running
    assert "\x1b[" in text  # with terminal control sequences, not plain lines
    assert "conformance: 4/4" not in text
