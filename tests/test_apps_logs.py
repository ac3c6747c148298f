"""The programs' structlog setup: JSON or console lines on whatever stderr is now."""

from __future__ import annotations

import io
import json
import logging
import sys
from collections.abc import Iterator

import pytest
import structlog

from apps.logs import configure_logging


@pytest.fixture(autouse=True)
def _reset_structlog() -> Iterator[None]:
    yield
    structlog.reset_defaults()


def test_lines_follow_stderr_when_it_is_replaced(monkeypatch: pytest.MonkeyPatch) -> None:
    configure_logging(json_logs=True)
    log = structlog.get_logger("tilenet.test")
    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    log.info("one", n=1)
    first.close()  # what pytest's capture does to the stream of a finished test
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    log.warning("two", n=2)  # no "I/O operation on closed file"
    line = json.loads(second.getvalue())
    assert (line["event"], line["level"], line["n"]) == ("two", "warning", 2)
    assert "timestamp" in line


def test_level_filters(monkeypatch: pytest.MonkeyPatch) -> None:
    configure_logging(level=logging.WARNING)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    log = structlog.get_logger("tilenet.test")
    log.info("hidden")
    log.error("shown")
    assert "hidden" not in err.getvalue()
    assert "shown" in err.getvalue()


def test_a_command_without_log_options_keeps_log_lines_off_stdout() -> None:
    """``tilenet conformance`` configures no logging of its own: the simulated tile's
    ``motor_fault`` warnings go to stderr (``apps.cli.main``), never between the
    PASS lines on stdout, and nothing below WARNING is shown."""
    from tests.cli_served import tilenet

    done = tilenet("conformance", "--port", "sim://1x1", "-k", "faults.stall")
    assert done.returncode == 0, done.stderr
    assert [ln for ln in done.stdout.splitlines() if "motor_fault" in ln] == []
    assert done.stdout.splitlines()[-1].startswith("1 passed"), done.stdout
    assert "motor_fault" in done.stderr
    assert "[info" not in done.stderr
