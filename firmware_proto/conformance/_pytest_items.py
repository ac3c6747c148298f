"""The active half of the pytest plugin, loaded only when ``--tile-port`` is given.

One :class:`CaseItem` per conformance case, under one :class:`SuiteCollector`
node; every item asks the session-wide :class:`~firmware_proto.conformance.runner.SuiteDriver`
to run its case on the endpoint that stays open for the whole pytest session.
"""

from __future__ import annotations

import re
from collections.abc import Generator
from typing import Any

import pytest

from firmware_proto.conformance.case import Case
from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import CaseResult, Outcome, SuiteDriver, all_cases

__all__ = ["CaseItem", "ConformancePlugin", "SuiteCollector"]

COLLECTOR_NAME = "tile-conformance"


class CaseFailure(Exception):
    """Raised by a CaseItem whose case failed or errored; carries the result."""

    def __init__(self, result: CaseResult) -> None:
        self.result = result
        super().__init__(result.message)


def _root(text: str) -> tuple[int, int, int]:
    values = [int(v) for v in text.split(",")]
    if len(values) == 2:
        values.append(0)
    if len(values) != 3:
        raise pytest.UsageError(f"--tile-root: expected ROW,COL[,YAW], got {text!r}")
    return values[0], values[1], values[2]


def _grid(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    match = re.fullmatch(r"([0-9]+)[xX]([0-9]+)", text)
    if match is None:
        raise pytest.UsageError(f"--tile-grid: expected ROWSxCOLS, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def options_from_config(config: pytest.Config) -> SuiteOptions:
    """SuiteOptions from the ``--tile-*`` command-line options."""
    return SuiteOptions(
        config.getoption("tile_port"),
        reply_timeout_s=config.getoption("tile_timeout"),
        baud=config.getoption("tile_baud"),
        root=_root(config.getoption("tile_root")),
        grid=_grid(config.getoption("tile_grid")),
        time_scale=config.getoption("tile_time_scale"),
    )


class SuiteCollector(pytest.Collector):
    """Parent node of the case items (not a file: the cases live in the package)."""

    def collect(self) -> list[pytest.Item | pytest.Collector]:
        plugin = self.config.pluginmanager.get_plugin("firmware_proto.conformance.items")
        assert isinstance(plugin, ConformancePlugin)
        return [CaseItem.from_parent(self, name=c.id, case=c, plugin=plugin) for c in all_cases()]


class CaseItem(pytest.Item):
    """One conformance case as a pytest test."""

    def __init__(self, *, case: Case, plugin: ConformancePlugin, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.case = case
        self.plugin = plugin
        self.user_properties.append(("clause", case.clause))
        self.user_properties.append(("rule", case.title))

    def runtest(self) -> None:
        result = self.plugin.driver().run(self.case)
        self.user_properties.append(("loop_seconds", f"{result.duration_s:.3f}"))
        if result.outcome is Outcome.SKIPPED:
            pytest.skip(f"{self.case.clause} {result.message}")
        if result.outcome is not Outcome.PASSED:
            raise CaseFailure(result)

    def repr_failure(self, excinfo: Any, style: Any = None) -> str:
        if isinstance(excinfo.value, CaseFailure):
            r = excinfo.value.result
            return f"{r.outcome.value.upper()} {self.case.clause} {self.case.title}\n{r.message}"
        return str(super().repr_failure(excinfo))

    def reportinfo(self) -> tuple[Any, int | None, str]:
        return self.path, None, f"{self.case.clause} {self.case.id}: {self.case.title}"


class ConformancePlugin:
    """Adds the case items to the session and owns the driver (endpoint, loop)."""

    def __init__(self, config: pytest.Config) -> None:
        self.config = config
        self.options = options_from_config(config)
        self._driver: SuiteDriver | None = None

    def driver(self) -> SuiteDriver:
        if self._driver is None:
            self._driver = SuiteDriver(self.options)
        return self._driver

    @pytest.hookimpl(wrapper=True)
    def pytest_make_collect_report(
        self, collector: pytest.Collector
    ) -> Generator[None, pytest.CollectReport, pytest.CollectReport]:
        # Hang the suite under the session next to whatever the command line named,
        # so pytest collects, counts, selects (-k, -m) and reports it like any test.
        report = yield
        if isinstance(collector, pytest.Session) and report.passed:
            suite = SuiteCollector.from_parent(
                collector, name=COLLECTOR_NAME, nodeid=COLLECTOR_NAME
            )
            report.result.append(suite)
        return report

    def pytest_report_header(self, config: pytest.Config) -> str:
        clock = "real time" if self.options.realtime else "virtual time (looptime)"
        return f"tile conformance: {self.options.url} in {clock}"

    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        if self._driver is not None:
            self._driver.close()
            self._driver = None

    @pytest.fixture(scope="session")
    def tile_port(self) -> str:
        """The endpoint URL given with --tile-port."""
        return self.options.url

    @pytest.fixture(scope="session")
    def tile_suite_options(self) -> SuiteOptions:
        """SuiteOptions built from the --tile-* options (for open_endpoint)."""
        return self.options
