"""The suite's parts: the case table, hand-built frames, the move-time formula, URLs, JUnit."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_proto import messages as m
from firmware_proto.codec import Decoder, encode, pack_body
from firmware_proto.conformance.case import CaseFailed, require, require_close
from firmware_proto.conformance.clauses import CLAUSES
from firmware_proto.conformance.endpoint import SuiteOptions, split_realtime
from firmware_proto.conformance.frames import bad_crc_frame, header_for, raw_frame, unknown_type_id
from firmware_proto.conformance.junit import write_junit
from firmware_proto.conformance.profile import move_time_s, trapezoid_time_s
from firmware_proto.conformance.runner import (
    CaseResult,
    Outcome,
    SuiteResult,
    all_cases,
    new_event_loop,
    select_cases,
)
from firmware_proto.errors import CrcError, UnknownType, VersionMismatch
from firmware_proto.header import PROTOCOL_VERSION

VEL = 20 * math.pi / 9
ACC = 5 * math.pi / 6
#: Every case the issue asks for, by id.
REQUIRED = {
    "framing.valid_frame",
    "framing.bad_crc",
    "framing.garbage_then_valid",
    "framing.split_writes",
    "framing.oversized",
    "messages.ping",
    "messages.answers",
    "messages.info",
    "header.version_mismatch",
    "header.schema_mismatch",
    "messages.unknown_type",
    "enumeration.topology",
    "motion.set_pose",
    "motion.unreachable",
    "motion.saturate",
    "motion.joint_limits",
    "reliability.duplicate",
    "states.heartbeat_loss",
    "states.emergency_stop",
    "stage_commit.broadcast",
    "forwarding.farthest",
    "forwarding.broadcast",
    "forwarding.link_cut",
    "state.stream",
    # added for issue 9: the spec-and-suite fixes, Identify, and motor faults
    "messages.identify",
    # issue 9: every area the independent implementation found untested
    "messages.bad_body",
    "messages.canonical_encoding",
    "states.hold",
    "motion.vibrate",
    "motion.strain_limit",
    "config.ranges",
    "calibration.store",
    "forwarding.hop_limit",
    "forwarding.no_route",
    "faults.stall",
    "faults.encoder",
    "forwarding.look_ahead",
}


def test_every_required_case_exists_once_with_a_clause_and_bound() -> None:
    cases = all_cases()
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids))
    assert set(ids) == REQUIRED
    for c in cases:
        assert c.clause in CLAUSES.values(), c.id
        assert c.clause.startswith("§")
        assert 0 < c.budget_s <= 60
    assert {c.id for c in cases if c.multi_tile} == {
        "forwarding.farthest",
        "forwarding.broadcast",
        "forwarding.link_cut",
        "forwarding.hop_limit",
        "forwarding.look_ahead",
        "motion.strain_limit",
    }
    assert ids[-1] == "states.heartbeat_loss"  # runs last (see cases/__init__.py)


def test_select_cases_by_glob_and_substring() -> None:
    assert [c.id for c in select_cases(["framing.bad*"])] == ["framing.bad_crc"]
    assert {c.id for c in select_cases(["forwarding"])} == {
        "forwarding.farthest",
        "forwarding.broadcast",
        "forwarding.link_cut",
        "forwarding.hop_limit",
        "forwarding.no_route",
        "forwarding.look_ahead",
    }
    assert select_cases(["no-such-case"]) == []


def test_hand_built_frames_fail_exactly_the_intended_check() -> None:
    msg = m.Message(m.Ping(42), seq=7, src=0xFFFD, dst=0)
    assert raw_frame(header_for(msg), pack_body(msg.body)) == encode(msg)
    (crc,) = Decoder().feed(bad_crc_frame(msg))
    assert isinstance(crc, CrcError)
    (version,) = Decoder().feed(raw_frame(header_for(msg, version=2), pack_body(msg.body)))
    assert isinstance(version, VersionMismatch)
    assert version.header.seq == 7
    t = unknown_type_id()
    assert t not in m.CATALOGUE
    (unknown,) = Decoder().feed(raw_frame(header_for(msg, type=t, schema=0), b"\x90"))
    assert isinstance(unknown, UnknownType)
    assert PROTOCOL_VERSION == 1


def test_trapezoid_time_known_values() -> None:
    # Short move: triangular, 2·sqrt(d/a); long move: d/v + v/a.
    assert trapezoid_time_s(0.0, VEL, ACC) == 0.0
    assert trapezoid_time_s(1.0, VEL, ACC) == pytest.approx(2 * math.sqrt(1.0 / ACC))
    assert trapezoid_time_s(30.0, VEL, ACC) == pytest.approx(30.0 / VEL + VEL / ACC)
    assert move_time_s((0.7, 0.7, 0.7), (0.7, 0.2, 1.0), VEL, ACC) == pytest.approx(
        trapezoid_time_s(0.5, VEL, ACC)
    )
    with pytest.raises(ValueError, match="limits"):
        trapezoid_time_s(1.0, 0.0, ACC)
    with pytest.raises(ValueError, match="start angles"):
        move_time_s((0.1,), (0.1, 0.2), VEL, ACC)


@given(
    st.floats(0.0, 50.0),
    st.floats(0.0, 50.0),
    st.floats(0.1, 20.0),
    st.floats(0.1, 20.0),
)
def test_trapezoid_time_is_monotone_continuous_and_respects_limits(
    d1: float, d2: float, vel: float, acc: float
) -> None:
    a, b = sorted((d1, d2))
    ta, tb = trapezoid_time_s(a, vel, acc), trapezoid_time_s(b, vel, acc)
    assert ta <= tb + 1e-12
    # No profile beats the speed limit or the acceleration limit.
    assert tb >= b / vel - 1e-9
    assert tb >= 2 * math.sqrt(b / acc) - 1e-9 or b * acc >= vel * vel
    # Continuous at the triangle/trapezoid boundary d = v²/a.
    edge = vel * vel / acc
    assert trapezoid_time_s(edge * (1 - 1e-9), vel, acc) == pytest.approx(
        trapezoid_time_s(edge, vel, acc), rel=1e-6
    )


def test_split_realtime_and_loop_choice() -> None:
    assert split_realtime("sim://4x4") == ("sim://4x4", False)
    assert split_realtime("sim://4x4?realtime=1&seed=3") == ("sim://4x4?seed=3", True)
    assert split_realtime("sim://2x2?realtime=0") == ("sim://2x2", False)
    assert split_realtime("/dev/ttyACM0") == ("/dev/ttyACM0", True)
    assert split_realtime("socket://h:1") == ("socket://h:1", True)
    assert not SuiteOptions("sim://4x4").realtime
    assert SuiteOptions("sim://4x4?realtime=1").realtime
    assert SuiteOptions("sim://4x4").expected_grid == (4, 4)
    assert SuiteOptions("/dev/pts/3").expected_grid is None
    virtual = new_event_loop(SuiteOptions("sim://1x1"))
    real = new_event_loop(SuiteOptions("/dev/pts/3"))
    try:
        assert type(virtual).__module__.startswith("looptime")
        assert not type(real).__module__.startswith("looptime")
    finally:
        virtual.close()
        real.close()


def test_require_states_clause_expected_and_got() -> None:
    require(True, "§2.6", "x", expected=1, got=1)
    with pytest.raises(CaseFailed) as info:
        require(False, "§2.6", "reply to a bad-CRC frame", expected="none", got="Pong")
    assert str(info.value) == "§2.6: reply to a bad-CRC frame: expected none, got Pong"
    assert info.value.clause == "§2.6"
    with pytest.raises(CaseFailed, match=r"± 0\.5 mm"):
        require_close(91.0, 90.0, 0.5, "§7.2", "r", unit="mm")


def test_junit_counts_and_messages(tmp_path: Path) -> None:
    cases = all_cases()[:3]
    suite = SuiteResult("sim://1x1", shape=(1, 1), virtual_time=True, duration_s=1.5)
    suite.results = [
        CaseResult(cases[0], Outcome.PASSED, "", 0.1),
        CaseResult(cases[1], Outcome.FAILED, "§2.6: boom", 0.2),
        CaseResult(cases[2], Outcome.SKIPPED, "single-tile endpoint", 0.0),
    ]
    root = ET.parse(write_junit(suite, tmp_path / "a" / "j.xml")).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("skipped")) == ("3", "1", "1")
    failure = root.find(f"testcase[@name='{cases[1].id}']/failure")
    assert failure is not None
    assert failure.get("message") == "§2.6: boom"
    assert not suite.ok
