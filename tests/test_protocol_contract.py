"""The message contract (cls.CONTRACT) and the flag rule of firmware_proto.contract."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from protocol_strategies import message_strategy

import firmware_proto as fp
from firmware_proto import contract as c
from firmware_proto import messages as m
from firmware_proto.header import Flags

T12 = fp.tile_address(1, 2)

#: The contract as the spec states it (docs/protocol.md §7.1, §8.3): request →
#: (typed reply or None = Ack, query, motion, de-duplicated, broadcast allowed).
#: Written out here on purpose: a change to a declaration must be a deliberate
#: change to this table too.
TABLE: dict[type[m.Body], tuple[type[m.Body] | None, bool, bool, bool, bool]] = {
    m.Enumerate: (None, False, False, True, False),
    m.Assign: (None, False, False, True, False),
    m.GetNeighbours: (m.NeighbourReport, True, False, True, False),
    m.Ping: (m.Pong, True, False, True, False),
    m.GetInfo: (m.Info, True, False, True, False),
    m.SetPose: (m.PoseTaken, False, True, True, False),
    m.SetJointAngles: (None, False, True, True, False),
    m.Identify: (None, False, False, True, True),
    m.Hold: (None, False, False, True, True),
    m.Vibrate: (None, False, True, True, False),
    m.StagePose: (m.PoseTaken, False, True, True, False),
    m.Commit: (None, False, True, True, True),
    m.Stop: (None, False, False, True, True),
    m.EmergencyStop: (None, False, False, True, True),
    m.Resume: (None, False, False, True, True),
    m.Heartbeat: (None, False, False, True, True),
    m.GetState: (m.StateReport, True, False, True, False),
    m.StreamState: (None, False, False, True, False),
    m.SetCalibration: (None, False, False, True, False),
    m.GetCalibration: (m.Calibration, True, False, True, False),
    m.GetConfig: (m.ConfigValue, True, False, True, False),
    m.SetConfig: (m.ConfigValue, False, False, True, False),
    m.LinkDisable: (None, False, False, True, False),
    m.InjectMotorFault: (None, False, False, True, False),
}
LINK_LOCAL = {m.NeighbourPose, m.LinkState}
QUERIES = {m.Ping, m.GetInfo, m.GetState, m.GetNeighbours, m.GetCalibration, m.GetConfig}

_FLAGS = st.sampled_from(
    [Flags.NONE, Flags.ACK_REQUESTED, Flags.RETRANSMIT, Flags.ACK_REQUESTED | Flags.RETRANSMIT]
)
_DST = st.sampled_from([fp.LOCAL, T12, fp.HOST, fp.BROADCAST])


def test_every_catalogue_class_declares_its_own_contract() -> None:
    for cls in m.CATALOGUE.values():
        assert "CONTRACT" in vars(cls), cls.__name__
        assert isinstance(cls.CONTRACT, c.Contract)


def test_the_declared_contract_is_the_spec_table() -> None:
    assert list(c.requests()) == sorted(TABLE, key=lambda cls: cls.TYPE)
    for cls, (reply, query, motion, dedup, broadcast) in TABLE.items():
        k = cls.CONTRACT
        assert k.role is c.Role.REQUEST, cls.__name__
        assert (k.reply, k.query, k.motion, k.dedup, k.broadcast) == (
            reply,
            query,
            motion,
            dedup,
            broadcast,
        ), cls.__name__
    assert {cls for cls in TABLE if cls.CONTRACT.query} == QUERIES
    for cls in m.CATALOGUE.values():
        if cls in LINK_LOCAL:
            assert cls.CONTRACT == c.LINK_LOCAL
        elif cls not in TABLE:
            assert cls.CONTRACT == c.REPLY, cls.__name__
    assert {cls.__name__ for cls in c.broadcasts()} == {
        "Identify",
        "Hold",
        "Commit",
        "Stop",
        "EmergencyStop",
        "Resume",
        "Heartbeat",
    }


def test_contract_rejects_inconsistent_declarations() -> None:
    with pytest.raises(ValueError, match="query needs a typed reply"):
        c.request(query=True)
    with pytest.raises(ValueError, match="not a reply"):
        c.request(m.Ping)
    with pytest.raises(ValueError, match="no request contract"):
        c.Contract(c.Role.REPLY, m.Pong, dedup=False)
    with pytest.raises(ValueError, match="no request contract"):
        c.Contract(c.Role.LINK_LOCAL)  # de-duplicated link-local chatter


def _expected_success_reply(msg: fp.Message) -> type[m.Body] | None:
    # The flag rule, restated case by case from docs/protocol.md §7.1.
    cls = type(msg.body)
    if cls not in TABLE or msg.dst == fp.BROADCAST or msg.flags & Flags.RESPONSE:
        return None
    reply = TABLE[cls][0] or m.Ack
    if msg.flags & Flags.ACK_REQUESTED:
        return reply
    return reply if cls in QUERIES else None


@given(msg=message_strategy(), flags=_FLAGS, dst=_DST, response=st.booleans())
def test_success_reply_follows_the_flag_rule(
    msg: fp.Message, flags: Flags, dst: int, response: bool
) -> None:
    msg = fp.Message(
        msg.body, seq=msg.seq, src=msg.src, dst=dst, flags=flags | (Flags.RESPONSE * response)
    )
    want = _expected_success_reply(msg)
    assert c.success_reply_kind(msg) is want
    assert c.expects_reply(msg) is (want is not None)
    # Errors are never silent: every unicast request frame is nacked when refused.
    unicast_request = type(msg.body) in TABLE and dst != fp.BROADCAST and not response
    assert c.refusal_answered(msg) is unicast_request


def test_flag_rule_examples() -> None:
    def msg(body: m.Body, dst: int = T12, flags: Flags = Flags.NONE) -> fp.Message:
        return fp.Message(body, seq=1, src=fp.HOST, dst=dst, flags=flags)

    ack = Flags.ACK_REQUESTED
    assert c.success_reply_kind(msg(m.Ping(1))) is m.Pong
    assert c.success_reply_kind(msg(m.GetState(), flags=ack)) is m.StateReport
    assert c.success_reply_kind(msg(m.SetPose(0.0, 0.0, 90.0))) is None
    assert c.success_reply_kind(msg(m.SetPose(0.0, 0.0, 90.0), flags=ack)) is m.PoseTaken
    assert c.success_reply_kind(msg(m.Hold())) is None
    assert c.success_reply_kind(msg(m.Hold(), flags=ack)) is m.Ack
    assert c.success_reply_kind(msg(m.Enumerate(0, 0), dst=fp.LOCAL, flags=ack)) is m.Ack
    assert c.success_reply_kind(msg(m.Commit(1, 0), dst=fp.BROADCAST, flags=ack)) is None
    assert c.success_reply_kind(msg(m.Ping(1), dst=fp.BROADCAST)) is None
    assert c.success_reply_kind(msg(m.LinkState((True,) * 4), dst=fp.LOCAL, flags=ack)) is None
    assert c.success_reply_kind(msg(m.Pong(1), flags=ack)) is None
    assert not c.refusal_answered(msg(m.NeighbourPose(0, 0, 90, 0, 0, 90), dst=fp.LOCAL))
    assert c.refusal_answered(msg(m.SetPose(0.0, 0.0, 90.0)))


def test_request_flags_ask_for_an_answer_to_every_request() -> None:
    for cls in c.requests():
        flags = c.request_flags(cls)
        assert flags == (Flags.NONE if cls in QUERIES else Flags.ACK_REQUESTED), cls.__name__
    with pytest.raises(ValueError, match="Pong is a reply message, not a request"):
        c.request_flags(m.Pong(1))


def test_reply_classes_and_answers() -> None:
    assert c.reply_classes(m.Ping.TYPE) == (m.Pong, m.Nack)
    assert c.reply_classes(m.Hold.TYPE) == (m.Ack, m.Nack)
    assert c.reply_classes(m.Pong.TYPE) == ()
    assert c.reply_classes(0x7F) == ()
    req = fp.Message(m.SetPose(0.0, 0.0, 90.0), seq=5, src=fp.HOST, dst=T12)
    assert c.answers(req.reply(m.PoseTaken(0.0, 0.0, 90.0), src=T12), m.SetPose.TYPE)
    assert c.answers(req.nack(fp.NackCode.LATCHED, src=T12), m.SetPose.TYPE)
    assert c.answers(req.ack(src=T12), m.SetPose.TYPE)
    assert not c.answers(req.ack(src=T12), m.StagePose.TYPE)
    assert not c.answers(req.reply(m.Pong(1), src=T12), m.SetPose.TYPE)
    assert not c.answers(req.reply(m.Pong(1), src=T12), m.Pong.TYPE)
    # A Nack UNKNOWN_TYPE names a type outside the catalogue.
    unknown = req.reply(m.Nack(0x7F, fp.NackCode.UNKNOWN_TYPE, 0, 0x7F), src=T12)
    assert c.answers(unknown, 0x7F)


def test_registration_derives_fields_from_the_annotations() -> None:
    names = [f.name for f in m.SetPose.FIELDS]
    assert names == ["delta", "phi", "r", "saturate"]
    assert [f.name for f in m.NeighbourPose.FIELDS][3:] == [
        "target_delta",
        "target_phi",
        "target_r",
    ]
    # One shared codec serves several attributes, each bound to its own name.
    assert m.NeighbourPose.FIELDS[0] is not m.NeighbourPose.FIELDS[3]
    assert (
        m.NeighbourPose.FIELDS[3].signature()
        == "target_delta:" + (m.NeighbourPose.FIELDS[0].signature().split(":", 1)[1])
    )


def test_registration_refuses_incomplete_declarations() -> None:
    from dataclasses import dataclass
    from typing import Annotated

    from firmware_proto.fields import UInt
    from firmware_proto.messages.body import CATALOGUE, register

    free = 0x7E
    assert free not in CATALOGUE

    @dataclass(frozen=True, slots=True)
    class Plain(m.Body):
        """A field without its codec."""

        CONTRACT = c.request()
        count: int

    with pytest.raises(RuntimeError, match=r"Plain\.count: expected Annotated"):
        register(free)(Plain)

    @dataclass(frozen=True, slots=True)
    class Silent(m.Body):
        """No contract."""

        count: Annotated[int, UInt(0, 9, "", "a count")]

    with pytest.raises(RuntimeError, match="Silent: no CONTRACT declared"):
        register(free)(Silent)

    @dataclass(frozen=True, slots=True)
    class Twice(m.Body):
        """Fields stated twice."""

        CONTRACT = c.request()
        FIELDS = (UInt(0, 9, "", "a count").named("count"),)
        count: Annotated[int, UInt(0, 9, "", "a count")]

    with pytest.raises(RuntimeError, match="FIELDS is derived"):
        register(free)(Twice)
    with pytest.raises(RuntimeError, match="type id 0x10 used twice"):
        register(m.SetPose.TYPE)(Plain)
    assert free not in CATALOGUE


def test_every_request_but_assign_counts_as_executed() -> None:
    # §7.2.1: StateReport.executed counts requests carried out; Assign, the tiles'
    # own set-up, is not counted (the agent and the C core both read `counted`).
    counted = {cls for cls in c.requests() if cls.CONTRACT.counted}
    assert counted == set(c.requests()) - {m.Assign}
    assert not any(cls.CONTRACT.counted for cls in m.CATALOGUE.values() if cls not in counted)
