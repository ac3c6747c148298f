"""The sim bus in virtual time (looptime): timing, queuing, seeded faults, cut, kill, sim://."""

from __future__ import annotations

import asyncio
from typing import Any

import looptime
import pytest

from firmware_proto.link import BadLinkURL, Link, LinkBroken, LinkClosed, LinkUnavailable, open_link
from sim import link_scheme
from sim.bus import EndDead, FaultModel, SimBus, SimLink, TraceEvent
from sim.bus.faults import BernoulliStream
from sim.link_scheme import SIM_FORM, SimArraySpec, parse_sim_url


def now() -> float:
    return asyncio.get_running_loop().time()


def frame(n: int, fill: int = 0x5A) -> bytes:
    """An n-byte frame: n-1 non-zero bytes and the delimiter."""
    return bytes([fill]) * (n - 1) + b"\x00"


async def receive_for(link: Link, seconds: float) -> list[bytes]:
    """Every chunk received within ``seconds`` (virtual)."""
    got: list[bytes] = []
    try:
        async with asyncio.timeout(seconds):
            while True:
                got.append(await link.receive())
    except TimeoutError:
        pass
    return got


async def receive_timed(link: Link) -> tuple[bytes, float]:
    data = await link.receive()
    return data, now()


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_100_byte_frame_at_1mbaud_arrives_after_1ms_plus_latency() -> None:
    bus = SimBus()
    a, b = bus.cable("t0", "t1", baud=1_000_000, latency=50e-6)
    await asyncio.sleep(0.123)  # the wire is idle: timing starts at the send
    t0 = now()
    await a.send(frame(100))
    data, t1 = await receive_timed(b)
    assert data == frame(100)
    assert t1 - t0 == pytest.approx(1.0e-3 + 50e-6, abs=1e-9)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_baud_scales_byte_time() -> None:
    bus = SimBus()
    a, b = bus.cable("t0", "t1", baud=115_200, latency=0.0)
    t0 = now()
    await a.send(frame(12))
    _, t1 = await receive_timed(b)
    assert t1 - t0 == pytest.approx(12 * 10 / 115_200, abs=1e-6)  # looptime: 1 µs steps


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_usb_is_latency_only() -> None:
    bus = SimBus()
    host, tile = bus.usb("host", "t0", latency=125e-6)
    t0 = now()
    await host.send(frame(250))
    await host.send(frame(250, 0x11))
    first, t1 = await receive_timed(tile)
    second, t2 = await receive_timed(tile)
    assert (first, second) == (frame(250), frame(250, 0x11))
    assert t1 - t0 == pytest.approx(125e-6, abs=1e-9)
    assert t2 == t1  # no rate limit: both in the same instant, in order


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_back_to_back_frames_queue_and_directions_are_independent() -> None:
    bus = SimBus()
    a, b = bus.cable("t0", "t1", baud=1_000_000, latency=0.0)
    t0 = now()
    for k in range(3):
        await a.send(frame(100, k + 1))
    await b.send(frame(50))  # the other direction does not wait for a's frames
    back, tb = await receive_timed(a)
    assert back == frame(50)
    assert tb - t0 == pytest.approx(0.5e-3, abs=1e-9)
    arrivals = [await receive_timed(b) for _ in range(3)]
    assert [d for d, _ in arrivals] == [frame(100, k + 1) for k in range(3)]
    assert [t - t0 for _, t in arrivals] == pytest.approx([1e-3, 2e-3, 3e-3], abs=1e-9)
    # Once the wire is idle again a frame starts at its own send time.
    await asyncio.sleep(1.0)
    t3 = now()
    await a.send(frame(10))
    _, t4 = await receive_timed(b)
    assert t4 - t3 == pytest.approx(0.1e-3, abs=1e-9)


# Concurrent sends, cancellation, byte transparency and close are the Link contract:
# tests/test_link_contract.py runs it on a UART cable end and on a USB host end.


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_a_burst_sent_in_one_instant_arrives_in_wire_order() -> None:
    # A latency-only USB cable schedules every piece of a burst for the same instant,
    # where the event loop does not keep the order its timers were made in.
    bus = SimBus()
    host, tile = bus.usb("host", "t0")
    frames = [bytes([k]) * (1 + k % 7) + b"\x00" for k in range(1, 200)]
    for f in frames:
        await host.send(f)
    await host.send(b"\x00" + bytes(range(1, 256)) + b"\x00\x00")
    got = [await tile.receive() for _ in range(len(frames) + 3)]
    assert got == [*frames, b"\x00", bytes(range(1, 256)) + b"\x00", b"\x00"]


async def _carry(seed: int, faults: FaultModel, frames: int, size: int) -> tuple[bytes, SimBus]:
    """Send ``frames`` frames a→b on a fresh bus; return everything b received."""
    bus = SimBus(seed=seed)
    a, b = bus.cable("t0", "t1", faults=faults)
    sent = b"".join(frame(size, 1 + k % 255) for k in range(frames))
    for k in range(frames):
        await a.send(frame(size, 1 + k % 255))
    expected = len(sent) - bus.counters().bytes_dropped + bus.counters().bytes_inserted
    received = bytearray()
    async with asyncio.timeout(60.0):  # virtual seconds; 1e6 bytes take 10 s at 1 Mbaud
        while len(received) < expected:
            received += await b.receive()
    return bytes(received), bus


@pytest.mark.asyncio
# Nothing outside the loop feeds this test, so looptime need not idle 42 cycles per step.
@pytest.mark.looptime(noop_cycles=1)
async def test_byte_errors_at_seeded_rate_hit_expected_count_and_repeat() -> None:
    frames, size = 4000, 250  # 1e6 bytes: 100 corruptions expected at 1e-4
    faults = FaultModel(byte_corrupt_rate=1e-4)
    received, bus = await _carry(3, faults, frames, size)
    sent = b"".join(frame(size, 1 + k % 255) for k in range(frames))
    c = bus.counters()
    assert c.bytes_sent == len(sent) == 1_000_000
    assert 60 <= c.bytes_corrupted <= 140  # mean 100, σ ≈ 10
    # The counter is honest: exactly that many received bytes differ, each by one bit.
    diffs = [x ^ y for x, y in zip(sent, received, strict=True) if x != y]
    assert len(diffs) == c.bytes_corrupted
    assert all(d.bit_count() == 1 for d in diffs)
    assert c.bytes_delivered == len(sent)
    # Same seed → the same faults; another seed → others.
    again, bus2 = await _carry(3, faults, frames, size)
    assert again == received
    assert bus2.counters() == c
    other, _ = await _carry(4, faults, frames, size)
    assert other != received


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_byte_drops_and_inserts_are_counted() -> None:
    faults = FaultModel(byte_drop_rate=1e-3, byte_insert_rate=1e-3)
    received, bus = await _carry(7, faults, 400, 250)
    c = bus.counters()
    assert c.bytes_dropped > 0
    assert c.bytes_inserted > 0
    assert len(received) == c.bytes_sent - c.bytes_dropped + c.bytes_inserted
    assert c.bytes_delivered == len(received)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_frame_drop_and_delay_keep_wire_order() -> None:
    bus = SimBus(seed=1)
    a, b = bus.cable(
        "t0", "t1", latency=0.0, faults=FaultModel(frame_delay_rate=1.0, frame_delay_max=2e-3)
    )
    t0 = now()
    await a.send(frame(100, 1))
    await a.send(frame(100, 2))
    d1, t1 = await receive_timed(b)
    d2, t2 = await receive_timed(b)
    assert (d1, d2) == (frame(100, 1), frame(100, 2))
    assert 1e-3 <= t1 - t0 <= 3e-3
    assert t2 - t1 >= 1e-3  # queued behind the first, never overtaking
    assert bus.counters().frames_delayed == 2

    bus = SimBus(seed=1)
    a, b = bus.cable("t0", "t1", faults=FaultModel(frame_drop_rate=0.5))
    for k in range(1, 201):
        await a.send(frame(10, k))
    c = bus.counters()
    assert 60 < c.frames_dropped < 140
    got = await receive_for(b, 1.0)
    assert len(got) == 200 - c.frames_dropped
    assert [g[0] for g in got] == sorted(g[0] for g in got)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_byte_gap_stretches_the_frame() -> None:
    bus = SimBus()
    a, b = bus.cable("t0", "t1", latency=0.0, faults=FaultModel(byte_gap_rate=1.0, gap_bytes=4))
    t0 = now()
    await a.send(frame(100))
    data, t1 = await receive_timed(b)
    assert data == frame(100)
    assert t1 - t0 == pytest.approx(100 * 5 * 10e-6, abs=1e-9)  # each byte + 4 idle byte times
    assert bus.counters().byte_gaps == 100


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_cut_delivers_nothing_and_restore_works() -> None:
    bus = SimBus()
    a, b = bus.cable("t0", "t1", a_port="E", b_port="W", latency=1e-6)
    cable = bus.find("t1", "t0")
    await a.send(frame(100))
    await asyncio.sleep(0.5e-3)
    bus.cut("t0", "t1")  # bytes 0..48 arrived (byte k at (k+1)·10 µs + 1 µs)
    c = cable.counters
    assert (c.bytes_delivered, c.bytes_lost_to_cut) == (49, 51)
    await a.send(frame(20))
    await b.send(frame(20))
    with pytest.raises(TimeoutError):
        async with asyncio.timeout(0.1):
            await b.receive()
    with pytest.raises(TimeoutError):
        async with asyncio.timeout(0.1):
            await a.receive()
    assert cable.counters.bytes_lost_to_cut == 51 + 40
    cable.restore()
    t0 = now()
    await a.send(frame(30, 0x33))
    data, t1 = await receive_timed(b)
    # The 49 bytes received before the cut were never terminated: they lead the next chunk,
    # as on a real wire (the decoder rejects that chunk and resynchronises).
    assert data == frame(100)[:49] + frame(30, 0x33)
    assert t1 - t0 == pytest.approx(0.3e-3 + 1e-6, abs=1e-9)
    await b.send(frame(5))
    assert await a.receive() == frame(5)


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_kill_and_restart_a_tile() -> None:
    bus = SimBus()
    host, t0_usb = bus.usb("host", "t0")
    t0_e, t1_w = bus.cable("t0", "t1", a_port="E", b_port="W")
    await t1_w.send(frame(100))
    await asyncio.sleep(0.5e-3)
    bus.kill("t0")
    assert not bus.is_alive("t0")
    for end in (t0_usb, t0_e, host):  # the tile's ends, and the host's USB end (device gone)
        with pytest.raises(LinkBroken) as caught:
            await end.receive()
        assert isinstance(caught.value.__cause__, EndDead)
        with pytest.raises(LinkBroken):
            await end.send(frame(3))
    await t1_w.send(frame(10))  # a UART peer sees no error; the bytes are lost
    await asyncio.sleep(0.01)
    counters = bus.find("t0", "t1").counters
    # 49 bytes had arrived before the kill (and died with the tile's buffer); the rest of
    # the frame and the later 10 bytes never reached a live receiver.
    assert (counters.bytes_delivered, counters.bytes_lost_to_dead_end) == (49, 51 + 10)
    bus.restart("t0")
    assert all(end.is_open for end in bus.ends("t0").values())
    await t1_w.send(frame(10, 0x44))
    assert await t0_e.receive() == frame(10, 0x44)  # empty buffer: nothing stale
    await host.send(frame(4))
    assert await t0_usb.receive() == frame(4)
    await t0_usb.close()
    with pytest.raises(LinkClosed):
        await t0_usb.send(frame(3))


async def _scenario(seed: int) -> list[TraceEvent]:
    bus = SimBus(seed=seed, trace=True)
    faults = FaultModel(
        byte_drop_rate=2e-3,
        byte_corrupt_rate=2e-3,
        byte_insert_rate=1e-3,
        byte_gap_rate=1e-3,
        frame_drop_rate=0.05,
        frame_delay_rate=0.05,
    )
    ends = [bus.cable(f"t{i}", f"t{i + 1}", faults=faults) for i in range(3)]

    async def chatter(link: SimLink, k: int) -> None:
        for j in range(40):
            await link.send(frame(20 + (j * 7 + k) % 200, 1 + (j + k) % 255))
            await asyncio.sleep(((j * 13 + k) % 5) * 1e-4)

    async def drain(link: SimLink) -> None:
        try:
            async with asyncio.timeout(0.5):
                while True:
                    await link.receive()
        except TimeoutError:
            pass

    async with asyncio.TaskGroup() as tg:
        for k, (x, y) in enumerate(ends):
            tg.create_task(chatter(x, k))
            tg.create_task(chatter(y, k + 10))
            tg.create_task(drain(x))
            tg.create_task(drain(y))
        await asyncio.sleep(0.02)
        bus.cut("t1", "t2")
        await asyncio.sleep(0.01)
        bus.restore("t1", "t2")
    assert bus.trace is not None
    return bus.trace


def _run_in_fresh_virtual_loop(seed: int) -> list[TraceEvent]:
    loop = looptime.new_event_loop(start=0)
    try:
        return loop.run_until_complete(_scenario(seed))
    finally:
        loop.close()


def test_determinism_two_runs_identical_traces() -> None:
    first = _run_in_fresh_virtual_loop(11)
    second = _run_in_fresh_virtual_loop(11)
    assert len(first) > 300
    assert first == second
    assert {e.kind for e in first} >= {"send", "deliver", "lost_to_cut", "frame_dropped"}
    assert _run_in_fresh_virtual_loop(12) != first


def test_fault_model_validation() -> None:
    with pytest.raises(ValueError, match="byte_drop_rate"):
        FaultModel(byte_drop_rate=1.5)
    with pytest.raises(ValueError, match="gap_bytes"):
        FaultModel(gap_bytes=0)
    with pytest.raises(ValueError, match="baud"):
        SimBus().cable("a", "b", baud=0)
    with pytest.raises(ValueError, match="two different nodes"):
        SimBus().cable("a", "a")


def test_bernoulli_stream_rate_and_edges() -> None:
    import random

    stream = BernoulliStream(random.Random(5), 0.01)
    hits = sum(len(stream.hits(1000)) for _ in range(100))  # 1e5 trials, mean 1000, σ ≈ 31
    assert 870 <= hits <= 1130
    assert BernoulliStream(random.Random(5), 1.0).hits(5) == [0, 1, 2, 3, 4]
    assert BernoulliStream(random.Random(5), 0.0).hits(10**6) == []


# -- sim:// ------------------------------------------------------------------------------


def test_parse_sim_url_forms() -> None:
    assert parse_sim_url("sim://4x4") == SimArraySpec(rows=4, cols=4)
    assert (parse_sim_url("sim://1x1").rows, parse_sim_url("sim://1x1").cols) == (1, 1)
    spec = parse_sim_url("sim://2x8?seed=3&baud=1000000&byte_error_rate=1e-4&usb_latency=1e-3")
    assert (spec.rows, spec.cols, spec.seed, spec.baud) == (2, 8, 3, 1_000_000)
    assert spec.faults == FaultModel(byte_corrupt_rate=1e-4)
    assert spec.usb_latency == 1e-3


@pytest.mark.parametrize(
    "url",
    [
        "sim://",
        "sim://4",
        "sim://4x",
        "sim://0x4",
        "sim://4x256",
        "sim://-1x4",
        "sim://4x4/extra",
        "sim://4x4?seed=abc",
        "sim://4x4?colour=red",
        "sim://4x4?byte_error_rate=2",
        "sim://4x4?byte_error_rate=nan",
        "sim://4x4?seed=1&seed=2",
        "sim://4x4?baud=0",
        "sim://4x4?latency=-1",
    ],
)
def test_bad_sim_urls_name_the_expected_form(url: str) -> None:
    with pytest.raises(BadLinkURL) as caught:
        parse_sim_url(url)
    assert caught.value.expected == SIM_FORM
    assert isinstance(caught.value, LinkUnavailable)


@pytest.mark.asyncio
async def test_sim_scheme_via_entry_point_rejects_a_bad_url() -> None:
    with pytest.raises(BadLinkURL, match="ROWSxCOLS"):
        await open_link("sim://four")


@pytest.mark.asyncio
async def test_sim_scheme_calls_the_virtual_array_hook(monkeypatch: pytest.MonkeyPatch) -> None:
    bus = SimBus()
    host, _tile = bus.usb("host", "t0")
    calls: list[tuple[SimArraySpec, dict[str, Any]]] = []

    async def open_sim_array_link(spec: SimArraySpec, **options: Any) -> Link:
        calls.append((spec, options))
        return host

    monkeypatch.setattr(link_scheme, "open_sim_array_link", open_sim_array_link)
    link = await open_link("sim://3x5?seed=9", realtime=True)
    assert link is host
    assert calls == [(SimArraySpec(rows=3, cols=5, seed=9), {"realtime": True})]
