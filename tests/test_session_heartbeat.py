"""HostSession.keep_alive, the project's one heartbeat loop, in virtual time (looptime)."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST
from firmware_proto.codec import Decoder
from firmware_proto.session import HostSession

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]

PERIOD_S = 0.1


class StallingLink:
    """A link that records when each frame was sent; the sends listed in ``stalls``
    take that long (a USB write blocked by a busy host), the rest are instant."""

    url = "test://stalling"

    def __init__(self, stalls: dict[int, float]) -> None:
        self.stalls = stalls
        self.sent: list[tuple[float, bytes]] = []

    async def send(self, frame: bytes) -> None:
        self.sent.append((asyncio.get_running_loop().time(), frame))
        await asyncio.sleep(self.stalls.get(len(self.sent) - 1, 0.0))

    async def receive(self) -> bytes:
        await asyncio.Event().wait()  # nothing ever arrives
        raise AssertionError("unreachable")


async def _beats(link: StallingLink, run_s: float) -> list[float]:
    async with HostSession(link) as session, asyncio.TaskGroup() as tg:  # type: ignore[arg-type]
        task = tg.create_task(session.keep_alive(PERIOD_S))
        await asyncio.sleep(run_s)
        task.cancel()
    times = []
    for t, frame in link.sent:
        (msg,) = Decoder().feed(frame)
        assert isinstance(msg, m.Message)
        assert isinstance(msg.body, m.Heartbeat)
        assert msg.dst == BROADCAST
        times.append(t)
    return [t - times[0] for t in times]


async def test_beats_are_on_a_fixed_grid() -> None:
    beats = await _beats(StallingLink({}), 1.05)
    assert beats == pytest.approx([k * PERIOD_S for k in range(11)])


async def test_a_stall_skips_missed_beats_without_a_burst_or_drift() -> None:
    # The third beat (t = 0.2 s) takes 0.25 s to send: the beats due at 0.3 and
    # 0.4 s are missed. One beat goes out at the next deadline ahead (0.5 s) and
    # the grid continues; no catch-up burst, no shift to 0.45 + k·0.1.
    beats = await _beats(StallingLink({2: 0.25}), 1.05)
    assert beats == pytest.approx([0.0, 0.1, 0.2, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    gaps = [b - a for a, b in itertools.pairwise(beats)]
    assert min(gaps) == pytest.approx(PERIOD_S)


async def test_a_stall_of_exactly_whole_periods_lands_on_the_grid() -> None:
    beats = await _beats(StallingLink({1: 0.3}), 0.75)
    assert beats == pytest.approx([0.0, 0.1, 0.5, 0.6, 0.7])
