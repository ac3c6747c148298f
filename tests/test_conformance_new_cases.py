"""Issue 9's new conformance cases: the healthy agent passes each, and each has a
broken agent (``tilenet.agent.faults_suite``) that fails it — and only it, among them.

In-process ``sim://`` endpoints in virtual time, as ``test_conformance_suite.py``.
"""

from __future__ import annotations

import pytest

from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import Outcome, SuiteResult, run_suite_sync, select_cases
from sim.virtual_array import VirtualArrayConfig
from tilenet.agent import AgentFaults

NEW_CASES = [
    "states.hold",
    "motion.vibrate",
    "config.ranges",
    "calibration.store",
    "messages.bad_body",
    "messages.canonical_encoding",
    "forwarding.hop_limit",
    "forwarding.no_route",
    "motion.strain_limit",
]


def _run(url: str, faults: AgentFaults | None = None) -> SuiteResult:
    options: dict[str, object] = {}
    if faults is not None:
        options["config"] = VirtualArrayConfig(all_faults=faults)
    return run_suite_sync(SuiteOptions(url, link_options=options), select_cases(NEW_CASES))


def _not_passed(suite: SuiteResult) -> dict[str, str]:
    return {r.case.id: r.message for r in suite.results if r.outcome is not Outcome.PASSED}


@pytest.mark.parametrize("url", ["sim://1x1", "sim://2x2"])
def test_healthy_agent_passes_the_new_cases(url: str) -> None:
    suite = _run(url)
    assert [r.case.id for r in suite.results] == sorted(
        NEW_CASES, key=[c.id for c in select_cases(NEW_CASES)].index
    )
    skipped = {r.case.id for r in suite.results if r.outcome is Outcome.SKIPPED}
    multi = {"forwarding.hop_limit", "motion.strain_limit"}
    assert skipped == (multi if url == "sim://1x1" else set())
    failed = {k: v for k, v in _not_passed(suite).items() if k not in skipped}
    assert not failed


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ("ignore_hold", {"states.hold"}),
        ("ignore_vibrate", {"motion.vibrate"}),
        ("unchecked_config", {"config.ranges"}),
        ("forget_calibration", {"calibration.store"}),
        ("silent_bad_body", {"messages.bad_body"}),
        ("silent_route_drops", {"forwarding.hop_limit", "forwarding.no_route"}),
        ("forget_neighbour_poses", {"motion.strain_limit"}),
    ],
)
def test_each_broken_agent_fails_its_new_case(fault: str, expected: set[str]) -> None:
    suite = _run("sim://2x2", AgentFaults(**{fault: True}))
    failed = {r.case.id for r in suite.results if r.outcome is Outcome.FAILED}
    assert failed == expected, _not_passed(suite)
    errors = {r.case.id for r in suite.results if r.outcome is Outcome.ERROR}
    assert not errors, _not_passed(suite)
