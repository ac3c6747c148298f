"""Enumeration epochs (docs/protocol.md §7.4.4): an already-enumerated array re-enumerates.

The issue's bench case: a firmware is not power-cycled between two host programs,
so the second program's Enumerate must make every tile take a new assignment and
report it again. In-process, on a virtual array in virtual time; the conformance
suite itself run twice against one array is in ``test_conformance_rerun.py``.
"""

from __future__ import annotations

import asyncio

from firmware_proto import messages as m
from firmware_proto.addresses import LOCAL, tile_address
from firmware_proto.conformance.endpoint import unsolicited_reporters
from firmware_proto.exchange import HostExchange
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, run_virtual
from tilenet.host import DEFAULT_RETRY, ArrayClient

ALL_3X3 = {tile_address(r, c) for r in range(3) for c in range(3)}


def test_every_enumeration_makes_every_tile_report_again() -> None:
    async def scenario() -> tuple[set[int], set[int], set[int | None]]:
        async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s)
            with s.capture() as first:
                await client.enumerate(settle_s=0.3)
            with s.capture() as second:  # the same array, a second program's enumeration
                await client.enumerate(settle_s=0.3)
            await client.discover()
            epochs = {agent.state.epoch for _, agent in va.tiles()}
            return unsolicited_reporters(first), unsolicited_reporters(second), epochs

    first, second, epochs = run_virtual(scenario)
    assert first == ALL_3X3
    assert second == ALL_3X3
    assert len(epochs) == 1  # one enumeration in force everywhere
    assert None not in epochs


def test_the_same_root_and_epoch_is_not_a_new_enumeration() -> None:
    """Only the root re-takes an Enumerate repeated under the held epoch; the rest keep it."""

    async def scenario() -> tuple[set[int], set[int]]:
        async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            with s.capture() as first:
                await s.command(m.Enumerate(0, 0, 0, 0, 0, epoch=7), dst=LOCAL)
                await asyncio.sleep(0.3)
            with s.capture() as again:  # a new seq, so not a duplicate: executed
                await s.command(m.Enumerate(0, 0, 0, 0, 0, epoch=7), dst=LOCAL)
                await asyncio.sleep(0.3)
            assert all(agent.state.epoch == 7 for _, agent in va.tiles())
            return unsolicited_reporters(first), unsolicited_reporters(again)

    first, again = run_virtual(scenario)
    assert first == {tile_address(r, c) for r in range(2) for c in range(2)}
    assert again == {tile_address(0, 0)}


def test_a_session_never_repeats_an_epoch_and_sessions_start_apart() -> None:
    core = HostExchange()
    epochs = [core.new_epoch() for _ in range(1000)]
    assert len(set(epochs)) == 1000
    assert all(0 <= e <= 0xFFFFFFFF for e in epochs)
    # Deterministic under a fixed first seq (tests), different for different seqs.
    assert HostExchange(first_seq=5).new_epoch() == HostExchange(first_seq=5).new_epoch()
    assert HostExchange(first_seq=5).new_epoch() != HostExchange(first_seq=6).new_epoch()
