"""structlog for the command-line programs: one configuration, to stderr.

The runtime (coordinator, agents, session) logs with structlog and never
prints; a program decides where the lines go and how much of them. The
logger writes to whatever ``sys.stderr`` is when a line is logged, so a test
that swaps stderr (pytest's capture) never leaves a closed file behind.
"""

from __future__ import annotations

import logging
import sys
from typing import Any

import structlog

__all__ = ["configure_logging"]


def _stderr_logger(*_args: Any) -> structlog.PrintLogger:
    return structlog.PrintLogger(file=sys.stderr)


def configure_logging(*, json_logs: bool = False, level: int = logging.INFO) -> None:
    """structlog to stderr at ``level`` and above: console lines, or JSON lines."""
    renderer: Any = (
        structlog.processors.JSONRenderer()
        if json_logs
        else structlog.dev.ConsoleRenderer(colors=sys.stderr.isatty())
    )
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=_stderr_logger,
        cache_logger_on_first_use=False,
    )
