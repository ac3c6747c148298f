"""The conformance suite against the virtual array: the healthy agent passes, each faulty one fails.

Each run opens a ``sim://`` endpoint through the link registry, exactly as a user
would, on a looptime (virtual time) loop chosen by the runner. Faulty agents are
injected through the sim scheme's ``config`` option (a VirtualArrayConfig).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import pytest
from conformance_runs import not_passed, run_sim

from firmware_proto.addresses import BROADCAST
from firmware_proto.codec import Decoder, encode
from firmware_proto.conformance.endpoint import SuiteOptions
from firmware_proto.conformance.runner import (
    Outcome,
    SuiteResult,
    all_cases,
    run_suite_sync,
    select_cases,
)
from firmware_proto.header import Flags
from firmware_proto.link import register_scheme
from firmware_proto.link.registry import _registered
from firmware_proto.messages import Message
from sim.link_scheme import parse_sim_url
from sim.virtual_array import open_sim_array_link
from tilenet.agent import AgentFaults

MULTI_TILE = {
    "forwarding.farthest",
    "forwarding.broadcast",
    "forwarding.link_cut",
    "forwarding.hop_limit",
    "motion.strain_limit",
    "forwarding.look_ahead",
}


def outcomes(suite: SuiteResult) -> dict[str, Outcome]:
    return {r.case.id: r.outcome for r in suite.results}


def test_healthy_1x1_passes_and_skips_multi_tile_cases() -> None:
    suite = run_sim("sim://1x1")
    assert suite.virtual_time
    assert suite.shape == (1, 1)
    got = outcomes(suite)
    assert {k for k, v in got.items() if v is Outcome.SKIPPED} == MULTI_TILE
    assert all(v is Outcome.PASSED for k, v in got.items() if k not in MULTI_TILE), not_passed(
        suite
    )


def test_healthy_4x4_passes_every_case() -> None:
    suite = run_sim("sim://4x4")
    assert suite.shape == (4, 4)
    assert len(suite.results) == len(all_cases())  # one result per case, none lost
    assert not not_passed(suite)
    # The whole run fits the budget in simulated seconds (issue: ~60 s).
    assert suite.duration_s < 60.0


def test_rotated_tiles_pass_the_frame_dependent_cases() -> None:
    # (2, 2) is the farthest tile from the root (0, 0): set_pose drives it in the array
    # frame through its yaw; link_cut and enumeration work in physical ports.
    yaws = {(1, 1): 1, (2, 2): 3, (0, 1): 2}
    options = SuiteOptions("sim://3x3", link_options={"yaws": yaws})
    cases = select_cases(["enumeration.*", "motion.set_pose", "forwarding.*", "stage_commit.*"])
    suite = run_suite_sync(options, cases)
    assert len(suite.results) == len(cases) == 9  # + forwarding.hop_limit, .no_route, .look_ahead
    assert not not_passed(suite)


@pytest.mark.parametrize(
    ("url", "fault", "expected"),
    [
        ("sim://1x1", "accept_bad_crc", {"framing.bad_crc"}),
        ("sim://1x1", "never_latch_heartbeat", {"states.heartbeat_loss"}),
        ("sim://1x1", "never_detect_stall", {"faults.stall"}),
        ("sim://1x1", "refuse_identify_when_latched", {"messages.identify"}),
        ("sim://2x2", "execute_duplicates", {"reliability.duplicate", "forwarding.broadcast"}),
        ("sim://1x1", "replay_other_requests", {"reliability.duplicate"}),
        # The echoed frames also reach the host as extra replies and extra route drops,
        # which the hop-limit and no-route cases see.
        (
            "sim://1x2",
            "forward_to_arrival_port",
            {
                "forwarding.farthest",
                "forwarding.broadcast",
                "forwarding.hop_limit",
                "forwarding.no_route",
            },
        ),
        # On a grid with cycles the echoes also come back around the loop (each tile
        # echoes a frame once): the detour of link_cut shows them too, and only the
        # forwarding cases may fail (the stream case counts distinct frames).
        (
            "sim://2x2",
            "forward_to_arrival_port",
            {
                "forwarding.farthest",
                "forwarding.broadcast",
                "forwarding.link_cut",
                "forwarding.hop_limit",
            },
        ),
    ],
)
def test_each_faulty_agent_fails_exactly_its_case(url: str, fault: str, expected: set[str]) -> None:
    suite = run_sim(url, AgentFaults(**{fault: True}))
    failed = {k for k, v in outcomes(suite).items() if v is Outcome.FAILED}
    assert failed == expected, not_passed(suite)
    errors = {k for k, v in outcomes(suite).items() if v is Outcome.ERROR}
    assert not errors, not_passed(suite)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ("accept_bad_crc", {"framing.bad_crc"}),
        ("execute_duplicates", {"reliability.duplicate", "forwarding.broadcast"}),
        ("replay_other_requests", {"reliability.duplicate"}),
        ("never_latch_heartbeat", {"states.heartbeat_loss"}),
        (  # as on 2×2: the echoes also reach the host as extra replies (hop-limit case)
            "forward_to_arrival_port",
            {
                "forwarding.farthest",
                "forwarding.broadcast",
                "forwarding.link_cut",
                "forwarding.hop_limit",
            },
        ),
    ],
)
def test_each_faulty_agent_fails_its_case_on_4x4(fault: str, expected: set[str]) -> None:
    suite = run_sim("sim://4x4", AgentFaults(**{fault: True}))
    failed = {k for k, v in outcomes(suite).items() if v is not Outcome.PASSED}
    assert failed == expected, not_passed(suite)


def test_unopenable_endpoint_errors_every_case_with_the_reason() -> None:
    suite = run_suite_sync(SuiteOptions("/dev/tilenet-no-such-port"))
    assert suite.results
    assert all(r.outcome is Outcome.ERROR for r in suite.results)
    assert "cannot open /dev/tilenet-no-such-port" in suite.results[0].message
    assert not suite.ok


class _AskingForEverything:
    """A sim link whose host frames are rewritten to ask (ACK_REQUESTED) for every answer.

    The tiles then answer requests the host sent unasked: to the host that looks
    exactly like a tile breaking the flag rule (answering a request it was not
    asked to answer). Everything but ``send`` is the wrapped link's.
    """

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    async def send(self, data: bytes) -> None:
        items = Decoder().feed(data)
        if len(items) == 1 and isinstance(items[0], Message):
            msg = items[0]
            asked = msg.flags | Flags.ACK_REQUESTED
            if msg.dst != BROADCAST and not msg.flags & Flags.RESPONSE and msg.flags != asked:
                data = encode(dataclasses.replace(msg, flags=asked))
        await self._inner.send(data)


@pytest.fixture
def asking_scheme() -> Iterator[str]:
    async def factory(url: str, **options: Any) -> Any:
        spec = parse_sim_url(url.replace("asking://", "sim://"))
        return _AskingForEverything(await open_sim_array_link(spec))

    register_scheme("asking", factory)
    yield "asking://1x1"
    _registered.pop("asking", None)


def test_a_tile_answering_unasked_requests_fails_the_flag_rule_case(asking_scheme: str) -> None:
    suite = run_suite_sync(SuiteOptions(asking_scheme, grid=(1, 1)))
    failed = {k for k, v in outcomes(suite).items() if v is not Outcome.PASSED}
    assert failed == {"messages.answers"} | MULTI_TILE, not_passed(suite)
    result = next(r for r in suite.results if r.case.id == "messages.answers")
    assert "without ACK_REQUESTED: expected no reply" in result.message
