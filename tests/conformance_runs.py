"""Conformance suite runs against in-process ``sim://`` endpoints, for the suite's tests.

Faulty agents are injected through the sim scheme's ``config`` option (a
VirtualArrayConfig), on a looptime (virtual time) loop chosen by the runner.
"""

from __future__ import annotations

from collections.abc import Iterable

from firmware_proto.conformance.case import Case
from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import Outcome, SuiteResult, run_suite_sync
from sim.virtual_array import VirtualArrayConfig
from tilenet.agent import AgentFaults


def run_sim(
    url: str, faults: AgentFaults | None = None, cases: Iterable[Case] | None = None
) -> SuiteResult:
    """Run ``cases`` (default: all) against ``url``, every agent with ``faults``."""
    options: dict[str, object] = {}
    if faults is not None:
        options["config"] = VirtualArrayConfig(all_faults=faults)
    return run_suite_sync(SuiteOptions(url, link_options=options), cases)


def not_passed(suite: SuiteResult) -> dict[str, str]:
    """Message of every case that did not pass, by case id."""
    return {r.case.id: r.message for r in suite.results if r.outcome is not Outcome.PASSED}
