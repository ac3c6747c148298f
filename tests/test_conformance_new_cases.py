"""Issue 9's new conformance cases: the healthy agent passes each, and each has a
broken agent (``tilenet.agent.faults_suite``) that fails it — and only it, among them.

In-process ``sim://`` endpoints in virtual time, as ``test_conformance_suite.py``.
"""

from __future__ import annotations

import pytest
from conformance_runs import not_passed, run_sim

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
    "forwarding.look_ahead",
]


def _run(url: str, faults: AgentFaults | None = None) -> SuiteResult:
    return run_sim(url, faults, select_cases(NEW_CASES))


_MULTI = {"forwarding.hop_limit", "motion.strain_limit", "forwarding.look_ahead"}


@pytest.mark.parametrize(
    ("url", "skips"),
    [("sim://1x1", _MULTI), ("sim://2x2", {"forwarding.look_ahead"}), ("sim://2x3", set())],
)
def test_healthy_agent_passes_the_new_cases(url: str, skips: set[str]) -> None:
    suite = _run(url)
    assert [r.case.id for r in suite.results] == sorted(
        NEW_CASES, key=[c.id for c in select_cases(NEW_CASES)].index
    )
    skipped = {r.case.id for r in suite.results if r.outcome is Outcome.SKIPPED}
    assert skipped == skips
    failed = {k: v for k, v in not_passed(suite).items() if k not in skipped}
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
    suite = _run("sim://2x3", AgentFaults(**{fault: True}))
    failed = {r.case.id for r in suite.results if r.outcome is Outcome.FAILED}
    assert failed == expected, not_passed(suite)
    errors = {r.case.id for r in suite.results if r.outcome is Outcome.ERROR}
    assert not errors, not_passed(suite)


def test_an_agent_without_look_ahead_fails_the_look_ahead_case() -> None:
    """Alone: without LinkState the far end of the cut link stays unreachable after the
    case (X-first routes into the re-enabled near end, the far end still refuses), so
    the clean-up fails too and would error every later case."""
    config = VirtualArrayConfig(all_faults=AgentFaults(ignore_link_state=True))
    options = SuiteOptions("sim://2x3", link_options={"config": config})
    suite = run_suite_sync(options, select_cases(["forwarding.look_ahead"]))
    (result,) = suite.results
    assert result.outcome is Outcome.FAILED, result.message
    assert "ReplyTimeout: no reply to Ping" in result.message  # the dead end
