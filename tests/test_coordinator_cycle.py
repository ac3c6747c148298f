"""ArrayClient.cycle, the batch the coordinator, the dry run and discovery send:
one outcome per tile, over the virtual array's wire protocol, in virtual time."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

import pytest

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey, NackCode
from firmware_proto.session import HostSession, Nacked, ReplyTimeout
from sim.virtual_array import VirtualArray
from tilenet.control import Controller
from tilenet.coordinator import dry_run
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.host import requests as rq
from tilenet.host.requests import Timeout
from tilenet.regions import RegionPartition

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]


@contextlib.asynccontextmanager
async def _enumerated(rows: int, cols: int) -> AsyncIterator[tuple[VirtualArray, ArrayClient]]:
    """A virtual array and a client on it, enumerated and discovered."""
    async with (
        VirtualArray(rows, cols) as va,
        HostSession(va.host, retry=DEFAULT_RETRY) as session,
    ):
        client = ArrayClient(session, grid=(rows, cols))
        await client.enumerate()
        await client.discover()
        yield va, client


async def test_one_outcome_per_tile_and_a_failure_is_never_raised() -> None:
    async with _enumerated(2, 2) as (va, client):
        va.kill((1, 1))
        batch = [
            rq.set_pose((0, 0), (0.0, 0.1, 90.0)),
            rq.set_pose((0, 1), (0.0, 1.5, 100.0)),  # out of reach: refused
            rq.state((1, 0)),
            rq.hold((1, 1)),  # a dead tile: no answer after the retries
        ]
        out = await client.cycle(batch)
        assert list(out) == [(0, 0), (0, 1), (1, 0), (1, 1)]  # request order
        taken = out[(0, 0)]
        assert isinstance(taken, m.PoseTaken)
        assert taken.phi == pytest.approx(0.1, abs=1e-6)
        refused = out[(0, 1)]
        assert isinstance(refused, Nacked)
        assert refused.code is NackCode.UNREACHABLE_POSE
        assert isinstance(out[(1, 0)], m.StateReport)
        silent = out[(1, 1)]
        assert isinstance(silent, Timeout)
        assert isinstance(silent.error, ReplyTimeout)
        assert silent.error.attempts == DEFAULT_RETRY.retries + 1
        assert not silent.deadline_passed
        # The refusal and the silence are what a single request raises.
        with pytest.raises(Nacked):
            await client.request(batch[1])
        with pytest.raises(ReplyTimeout):
            await client.hold((1, 1))


async def test_a_deadline_cuts_the_cycle_short_and_keeps_what_arrived() -> None:
    async with _enumerated(1, 3) as (va, client):
        va.kill((0, 2))
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        seen: list[tuple[tuple[int, int], float, object]] = []
        out = await client.cycle(
            [rq.state((0, 0)), rq.state((0, 1)), rq.state((0, 2))],
            deadline=t0 + 0.04,
            on_outcome=lambda req, o: seen.append((req.tile, loop.time(), o)),
        )
        # Each outcome was handed over when it arrived (the far tile's reply later than the
        # near one's), the cut-short one at the deadline; the same values are returned.
        assert [t for t, _, _ in seen] == [(0, 0), (0, 1), (0, 2)]
        assert t0 < seen[0][1] < seen[1][1] < seen[2][1] == pytest.approx(t0 + 0.04, abs=1e-3)
        assert [o for _, _, o in seen] == list(out.values())
        assert loop.time() - t0 == pytest.approx(0.04, abs=1e-3)  # loop time, not wall
        assert isinstance(out[(0, 0)], m.StateReport)
        assert isinstance(out[(0, 1)], m.StateReport)
        cut = out[(0, 2)]
        assert isinstance(cut, Timeout)
        assert cut.deadline_passed
        assert "deadline" in str(cut)
        # The session is left clean: the next request to a live tile works.
        assert isinstance(await client.state((0, 1)), m.StateReport)


async def test_a_cycle_takes_one_request_per_tile() -> None:
    async with VirtualArray(1, 1) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(1, 1))
        with pytest.raises(ValueError, match="one request per tile"):
            await client.cycle([rq.hold((0, 0)), rq.stop((0, 0))])
        assert await client.cycle([]) == {}


async def test_concurrency_bounds_requests_in_flight() -> None:
    async with _enumerated(2, 2) as (va, client):
        in_flight = 0
        most = 0
        request = client.request

        async def counted(req: rq.TileRequest[m.Body]) -> m.Body:
            nonlocal in_flight, most
            in_flight += 1
            most = max(most, in_flight)
            try:
                return await request(req)
            finally:
                in_flight -= 1

        client.request = counted  # type: ignore[method-assign]
        out = await client.cycle((rq.info(t) for t in va.coords), concurrency=2)
        assert most == 2
        assert all(isinstance(v, m.Info) for v in out.values())


async def test_dry_run_flags_a_tile_that_enforces_another_strain_margin() -> None:
    geom = ArrayGeometry(rows=2, cols=2)
    async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(2, 2))
        ctl = Controller(RegionPartition(geom), (130.5, 130.5))
        clean = await dry_run(client, ctl, geom, start=(-130.5, 130.5))
        assert clean.problems == ()
        assert clean.strain_margin == pytest.approx(geom.strain_margin)
        await client.set_config((1, 1), ConfigKey.STRAIN_MARGIN, 0.2)
        ctl = Controller(RegionPartition(geom), (130.5, 130.5))
        report = await dry_run(client, ctl, geom, start=(-130.5, 130.5))
    assert report.strain_margin == pytest.approx(geom.strain_margin)  # the root's
    assert len(report.problems) == 1
    assert report.problems[0].startswith("tile (1, 1) enforces strain margin 0.200")
    assert not report.ok
