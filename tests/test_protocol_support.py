"""Addresses, de-duplication cache, timing formulas and link budget."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

import firmware_proto as fp
from firmware_proto.budget import frames_per_second, link_budget, max_stream_rate_hz, wire_bytes
from firmware_proto.examples import examples
from firmware_proto.timing import (
    commit_start_offset_us,
    hop_time_us,
    min_commit_delay_us,
    retry_schedule,
    wire_time_s,
)

P = fp.Port


def test_addresses() -> None:
    assert fp.tile_address(3, 7) == 0x0307
    assert fp.tile_coord(0x0307) == (3, 7)
    for reserved in (fp.BROADCAST, fp.HOST, fp.LOCAL, fp.UNASSIGNED):
        assert not fp.is_tile_address(reserved)
        with pytest.raises(ValueError, match="not a tile address"):
            fp.tile_coord(reserved)
    with pytest.raises(ValueError, match=r"0\.\.254"):
        fp.tile_address(255, 0)
    assert fp.neighbour_coord(2, 2, P.N) == (1, 2)
    assert fp.neighbour_coord(2, 2, P.E) == (2, 3)


@given(yaw=st.integers(0, 3), d=st.sampled_from([P.N, P.E, P.S, P.W]))
def test_yaw_learned_from_assign_matches_mounting(yaw: int, d: fp.Port) -> None:
    # The receiver's physical port facing back at the sender:
    arrival = fp.port_of_direction(fp.opposite(d), yaw)
    assert fp.yaw_from_link(d, arrival) == yaw
    assert fp.direction_of_port(arrival, yaw) == fp.opposite(d)


def test_quarter_turn_ccw_maps_north_port_to_west() -> None:
    assert fp.direction_of_port(P.N, 1) is P.W
    assert fp.direction_of_port(P.E, 1) is P.N
    assert fp.port_of_direction(P.W, 1) is P.N


def test_dedup_seen_window_and_capacity() -> None:
    c: fp.DedupCache[fp.Message] = fp.DedupCache(capacity=3, window=2.0)
    assert not c.seen(1, 10, now=0.0)
    assert c.seen(1, 10, now=1.0)
    assert not c.seen(2, 10, now=1.0)  # other source, same seq
    assert not c.seen(1, 10, now=2.5)  # expired after the window
    for seq in range(20, 24):
        c.seen(5, seq, now=3.0)
    assert len(c) == 3
    assert not c.seen(5, 20, now=3.0)


def test_dedup_stores_reply_for_retransmission() -> None:
    c: fp.DedupCache[str] = fp.DedupCache()
    assert c.reply_for(1, 1) is None
    c.seen(1, 1, now=0.0)
    c.store_reply(1, 1, "ack")
    assert c.seen(1, 1, now=0.5)
    assert c.reply_for(1, 1) == "ack"
    with pytest.raises(ValueError, match="capacity"):
        fp.DedupCache(capacity=0)


def test_dedup_other_request_under_the_same_seq_replaces_the_entry() -> None:
    c: fp.DedupCache[str] = fp.DedupCache(capacity=4, window=2.0)
    assert not c.seen(1, 7, now=0.0, request=fp.GetState())
    c.store_reply(1, 7, "state")
    assert c.seen(1, 7, now=0.1, request=fp.GetState())  # equal body: a retransmission
    assert c.reply_for(1, 7) == "state"
    assert not c.seen(1, 7, now=0.2, request=fp.Ping(3))  # other type: new
    assert c.reply_for(1, 7) is None  # the old reply is never replayed
    assert not c.seen(1, 7, now=0.3, request=fp.Ping(4))  # same type, other body: new
    assert c.seen(1, 7, now=0.4, request=fp.Ping(4))
    assert len(c) == 1
    # The replacement is dated when it was re-recorded, not when the seq was first used.
    assert c.seen(1, 7, now=2.2, request=fp.Ping(4))
    assert not c.seen(1, 7, now=2.4, request=fp.Ping(4))


def test_commit_compensation_starts_every_tile_together() -> None:
    n = len(fp.encode(fp.Message(fp.Commit(1, 50_000), seq=1, src=fp.HOST, dst=fp.BROADCAST)))
    t_hop = hop_time_us(n)
    assert t_hop == pytest.approx(n * 10 + 20.0)  # 1 Mbaud: 10 µs per byte
    starts = [h * t_hop + commit_start_offset_us(50_000, h, n) for h in range(63)]
    assert max(starts) - min(starts) == pytest.approx(0.0, abs=1e-6)
    assert min_commit_delay_us(62, n) == pytest.approx(62 * t_hop)
    assert commit_start_offset_us(100, 10, n) == 0.0  # clamped, never negative


def test_retry_schedule_and_wire_time() -> None:
    assert retry_schedule(0.05) == pytest.approx((0.05, 0.075, 0.1125, 0.16875))
    assert sum(retry_schedule(0.05)) < fp.DedupCache().window
    assert wire_time_s(35) == pytest.approx(350e-6)
    assert wire_time_s(35, baud=115_200) == pytest.approx(350 / 115_200)


def test_link_budget_uses_real_sizes() -> None:
    lines = link_budget()
    assert [b.type_id for b in lines] == [m.type for m in examples()]
    for b, m in zip(lines, examples(), strict=True):
        assert b.wire_bytes == len(fp.encode(m)) == wire_bytes(m)
        assert b.frames_per_s == pytest.approx(1e6 / (10 * b.wire_bytes))
    state = next(b for b in lines if b.name == "StateReport")
    assert max_stream_rate_hz(1) == pytest.approx(0.5 * state.frames_per_s)
    assert max_stream_rate_hz(16) == pytest.approx(max_stream_rate_hz(1) / 16)
    assert frames_per_second(100, 2e6) == pytest.approx(2000.0)
    with pytest.raises(ValueError, match="n_tiles"):
        max_stream_rate_hz(0)


def test_core_imports_no_io_or_numpy() -> None:
    import subprocess
    import sys

    code = (
        "import sys, firmware_proto, firmware_proto.budget, firmware_proto.timing, "
        "firmware_proto.vectors.generate, firmware_proto.contract, firmware_proto.exchange\n"
        "bad = [m for m in ('numpy', 'asyncio', 'serial', 'tilenet', 'sim') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
