"""The I/O-free host exchange (firmware_proto.exchange): no event loop, time passed in."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, tile_address
from firmware_proto.codec import decode_frame, encode
from firmware_proto.enums import NackCode
from firmware_proto.exchange import (
    ANSWERED_MEMORY,
    MAX_REKEYS,
    Duplicate,
    Echo,
    GiveUp,
    HostExchange,
    Matched,
    ReplyTimeout,
    Resend,
    RetryPolicy,
    SessionError,
    Stale,
    Undecodable,
    Unsolicited,
)
from firmware_proto.header import Flags
from firmware_proto.timing import ack_timeout_s, next_beat_s

TILE = tile_address(0, 0)
FAR = tile_address(2, 3)
POLICY = RetryPolicy(first_timeout_s=0.05, retries=2, backoff=1.5)
#: What a tile's duplicate cache answers for an earlier Hold under the same seq.
_HOLD_ACK = m.Ack(m.Hold.TYPE)


def _core(**kw: object) -> HostExchange:
    return HostExchange(retry=POLICY, first_seq=100, **kw)  # type: ignore[arg-type]


def _decoded(frame: bytes) -> m.Message:
    out = decode_frame(frame[:-1])
    assert isinstance(out, m.Message)
    return out


def test_start_encodes_once_and_sizes_the_deadline_from_that_frame() -> None:
    core = HostExchange(first_seq=0)
    core.root = TILE
    request = core.make(m.GetState(), dst=FAR)
    frame, deadline = core.start(request, 10.0)
    assert frame == encode(request)
    # Spec timeout: 5 hops from the root, this frame's size, a StateReport back.
    assert deadline == pytest.approx(10.0 + ack_timeout_s(5, len(frame), 120, core.baud))
    assert core.stats.sent == 1
    assert core.pending() == [request.seq]


def test_the_reply_is_matched_by_seq_type_and_source() -> None:
    core = _core()
    request = core.make(m.Ping(7), dst=TILE)
    core.start(request, 0.0)
    impostor = request.reply(m.Pong(7), src=FAR)
    assert isinstance(core.on_frame(impostor, 0.01), Unsolicited)
    wrong_nonce = request.reply(m.Pong(8), src=TILE)
    event = core.on_frame(wrong_nonce, 0.01)
    assert event == Stale(request.seq, wrong_nonce)
    good = request.reply(m.Pong(7), src=TILE)
    assert core.on_frame(good, 0.02) == Matched(request.seq, good)
    assert core.pending() == []
    assert core.on_frame(good, 0.03) == Duplicate(good)
    assert core.replies_to(request) == 2
    s = core.stats
    assert (s.replies, s.duplicate_replies, s.stale_replies, s.unsolicited) == (1, 1, 1, 2)


def test_a_forwarder_may_nack_and_a_local_request_accepts_any_tile() -> None:
    core = _core()
    far = core.make(m.Hold(), dst=FAR, flags=Flags.ACK_REQUESTED)
    local = core.make(m.Enumerate(0, 0), dst=LOCAL, flags=Flags.ACK_REQUESTED)
    core.start(far, 0.0)
    core.start(local, 0.0)
    other_nack = far.nack(NackCode.LATCHED, src=TILE)  # only the destination may say this
    assert isinstance(core.on_frame(other_nack, 0.0), Unsolicited)
    no_route = far.nack(NackCode.NO_ROUTE, src=TILE, detail=FAR)
    assert core.on_frame(no_route, 0.0) == Matched(far.seq, no_route)
    ack = local.ack(src=tile_address(4, 4))
    assert core.on_frame(ack, 0.0) == Matched(local.seq, ack)
    assert core.replies_to(local) == 1


def test_frames_of_our_own_and_unanswered_ones() -> None:
    core = _core()
    echo = core.make(m.Ping(1), dst=TILE)
    assert core.on_frame(echo, 0.0) == Echo(echo)
    stream = m.Message(m.Pong(1), seq=9, src=TILE, dst=HOST)  # no RESPONSE flag
    assert core.on_frame(encode(stream), 0.0) == Unsolicited(stream)
    bad = core.on_frame(b"\x05\x01\x00", 0.0)
    assert isinstance(bad, Undecodable)
    assert bad.error.kind == "cobs"
    assert core.stats.echoes == 1


def test_retries_resend_one_retransmission_frame_then_give_up() -> None:
    core = _core()
    request = core.make(m.Hold(), dst=TILE, flags=Flags.ACK_REQUESTED)
    _, deadline = core.start(request, 1.0)
    assert deadline == pytest.approx(1.05)
    steps = [core.on_deadline(request.seq, 1.05), core.on_deadline(request.seq, 1.125)]
    assert all(isinstance(s, Resend) for s in steps)
    first, second = steps
    assert isinstance(first, Resend)
    assert isinstance(second, Resend)
    assert first.frame is second.frame  # RETRANSMIT frame encoded once
    again = _decoded(first.frame)
    assert again.seq == request.seq
    assert again.flags == Flags.ACK_REQUESTED | Flags.RETRANSMIT
    assert dataclasses.replace(again, flags=request.flags) == request
    assert (first.deadline, second.deadline) == pytest.approx((1.05 + 0.075, 1.125 + 0.1125))
    end = core.on_deadline(request.seq, 1.2375)
    assert isinstance(end, GiveUp)
    assert isinstance(end.error, ReplyTimeout)
    assert end.error.attempts == POLICY.retries + 1
    assert end.error.request == request
    assert end.error.waited_s == pytest.approx(0.2375)
    assert core.pending() == []
    assert (core.stats.sent, core.stats.retransmissions) == (3, 2)


def test_without_retransmission_one_attempt_and_hand_built_frames() -> None:
    core = _core()
    request = core.make(m.Ping(3), dst=TILE)
    core.start(request, 0.0, retransmit=False)
    end = core.on_deadline(request.seq, 0.05)
    assert isinstance(end, GiveUp)
    assert end.error is not None
    assert end.error.attempts == 1
    deadline = core.start_frame(seq=500, dst=TILE, request_type=0x7F, now=2.0, wait_s=1.0)
    assert deadline == 3.0
    nack = m.Message(m.Nack(0x7F, NackCode.UNKNOWN_TYPE, 0, 0x7F), seq=500, src=TILE, dst=HOST)
    nack = dataclasses.replace(nack, flags=Flags.RESPONSE)
    assert core.on_frame(nack, 2.5) == Matched(500, nack)
    core.start_frame(seq=501, dst=TILE, request_type=0x7F, now=3.0, wait_s=1.0)
    assert core.on_deadline(501, 4.0) == GiveUp(None)


def test_a_stale_request_moves_to_a_fresh_seq_and_is_found_under_the_old() -> None:
    core = _core()
    request = core.make(m.GetState(), dst=TILE)
    core.start(request, 0.0)
    cached = request.reply(m.Ack(m.Hold.TYPE), src=TILE)  # an earlier Hold's, cached
    assert isinstance(core.on_frame(cached, 0.01), Stale)
    step = core.on_deadline(request.seq, 0.05)
    assert isinstance(step, Resend)
    fresh = _decoded(step.frame)
    assert fresh.seq != request.seq
    assert fresh.flags == request.flags  # a first transmission: no RETRANSMIT
    assert fresh.body == request.body
    assert step.deadline == pytest.approx(0.1)
    assert core.next_seq() not in (request.seq, fresh.seq)
    reply = fresh.reply(
        m.StateReport(0, 0, 90, (0.7,) * 3, (0.7,) * 3, False, 0, 0, (0,) * 8, 0, 0), src=TILE
    )
    assert core.on_frame(reply, 0.07) == Matched(request.seq, reply)
    assert core.replies_to(request) == 1
    assert core.replies_to(fresh) == 1
    assert (core.stats.rekeyed, core.stats.stale_replies) == (1, 1)


def test_rekeying_is_bounded() -> None:
    core = _core()
    request = core.make(m.Ping(1), dst=TILE)
    core.start(request, 0.0)
    seq, now = request.seq, 0.0
    for _ in range(MAX_REKEYS):
        core.on_frame(dataclasses.replace(request, seq=seq).reply(_HOLD_ACK, src=TILE), now)
        step = core.on_deadline(request.seq, now + 0.05)
        assert isinstance(step, Resend)
        seq, now = _decoded(step.frame).seq, now + 0.05
    core.on_frame(dataclasses.replace(request, seq=seq).reply(_HOLD_ACK, src=TILE), now)
    end = core.on_deadline(request.seq, now + 0.05)
    assert isinstance(end, GiveUp)
    assert end.error is not None
    assert end.error.attempts == MAX_REKEYS + 1


def test_start_refuses_broadcasts_and_seqs_in_flight() -> None:
    core = _core()
    with pytest.raises(ValueError, match="broadcasts are never answered"):
        core.start(core.make(m.Heartbeat(), dst=BROADCAST), 0.0)
    request = core.make(m.Ping(1), dst=TILE)
    core.start(request, 0.0)
    with pytest.raises(SessionError, match=f"seq {request.seq} already has a request"):
        core.start(request, 0.0)
    assert core.next_seq() != request.seq
    core.finish(request.seq)
    with pytest.raises(KeyError, match="no request in flight"):
        core.on_deadline(request.seq, 1.0)


def test_next_seq_wraps_and_skips_seqs_in_flight() -> None:
    core = HostExchange(first_seq=0xFFFE)
    held = core.make(m.Ping(1), dst=TILE)
    assert held.seq == 0xFFFF
    core.start(held, 0.0)
    core._seq = 0xFFFE  # the counter comes round to the held seq again
    assert core.next_seq() == 0


def test_answered_memory_is_bounded() -> None:
    core = _core()
    for i in range(ANSWERED_MEMORY + 10):
        request = core.make(m.Ping(i), dst=TILE)
        core.start(request, 0.0)
        core.on_frame(request.reply(m.Pong(i), src=TILE), 0.0)
    assert len(core._answered) <= ANSWERED_MEMORY
    assert core.stats.replies == ANSWERED_MEMORY + 10


@given(
    order=st.permutations(range(6)),
    copies=st.lists(st.integers(1, 3), min_size=6, max_size=6),
)
@settings(max_examples=60)
def test_each_request_is_matched_once_whatever_the_order(
    order: list[int], copies: list[int]
) -> None:
    core = _core()
    requests = [core.make(m.Ping(n), dst=TILE) for n in range(6)]
    for r in requests:
        core.start(r, 0.0)
    replies = [r.reply(m.Pong(n), src=TILE) for n, r in enumerate(requests)]
    stream = [replies[i] for i in order for _ in range(copies[i])]
    events = [core.on_frame(f, 0.01) for f in stream]
    matched = [e for e in events if isinstance(e, Matched)]
    assert sorted(e.key for e in matched) == sorted(r.seq for r in requests)
    by_seq = {r.seq: reply for r, reply in zip(requests, replies, strict=True)}
    assert all(e.reply == by_seq[e.key] for e in matched)
    assert sum(isinstance(e, Duplicate) for e in events) == sum(copies) - 6
    assert core.pending() == []


def test_next_beat_is_the_first_grid_deadline_ahead() -> None:
    assert next_beat_s(0.0, 0.1, 0.0) == pytest.approx(0.1)
    assert next_beat_s(0.0, 0.1, 0.05) == pytest.approx(0.1)
    assert next_beat_s(0.0, 0.1, 0.1) == pytest.approx(0.2)
    assert next_beat_s(5.0, 0.1, 5.449) == pytest.approx(5.5)
    assert next_beat_s(5.0, 0.1, 4.0) == pytest.approx(5.1)  # never before the first beat
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="period_s must be > 0"):
            next_beat_s(0.0, bad, 1.0)
