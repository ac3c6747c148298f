"""Identify (0x0A): a tile blinks its indicator for a while so a person finds it on the bench.

The agent keeps the indicator's state (``AgentState.identify_until``, loop s); the tests
read it from the virtual array's agents, drive it through the host client, and through
``tilenet tile … identify`` in-process and over a real pty against ``tilenet sim serve``.
"""

from __future__ import annotations

import asyncio

import pytest

from apps.cli import main
from firmware_proto import messages as m
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, run_virtual
from tests.cli_served import ServedArray, tilenet
from tilenet.host import DEFAULT_RETRY, ArrayClient


def _lit(va: VirtualArray) -> set[tuple[int, int]]:
    now = va.now
    return {rc for rc, agent in va.agents.items() if agent.state.identifying(now)}


def test_identify_lights_one_tile_for_its_interval_and_zero_stops_it() -> None:
    async def scenario() -> list[set[tuple[int, int]]]:
        async with VirtualArray(2, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s)
            await client.enumerate(settle_s=0.3)
            seen = [_lit(va)]
            await client.identify((1, 1), 2.0)
            seen.append(_lit(va))
            await asyncio.sleep(1.5)
            seen.append(_lit(va))  # still within 2 s
            await asyncio.sleep(1.0)
            seen.append(_lit(va))  # past it
            await client.identify((0, 1), 60.0)
            await client.identify((0, 1), 0.0)
            seen.append(_lit(va))
            return seen

    seen = run_virtual(scenario)
    assert seen == [set(), {(1, 1)}, {(1, 1)}, set(), set()]


def test_identify_is_obeyed_while_latched_and_moves_nothing() -> None:
    async def scenario() -> tuple[m.Ack, set[tuple[int, int]], bool, bool]:
        async with VirtualArray(1, 2) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s)
            await client.enumerate(settle_s=0.3)
            before = await client.state((0, 1))
            await client.estop((0, 1))
            ack = await client.identify((0, 1), 5.0)
            after = await client.state((0, 1))
            unchanged = after.joint_target == before.joint_target and not after.moving
            return ack, _lit(va), unchanged, va.agents[(0, 1)].state.latched

    ack, lit, unchanged, latched = run_virtual(scenario)
    assert isinstance(ack, m.Ack)
    assert lit == {(0, 1)}
    assert unchanged
    assert latched  # Identify does not clear the latch either


def test_a_broadcast_identify_lights_every_tile() -> None:
    async def scenario() -> set[tuple[int, int]]:
        async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s)
            await client.enumerate(settle_s=0.3)
            await client.identify(None, 10.0)
            await asyncio.sleep(0.2)  # the flood reaches the far corner
            return _lit(va)

    assert run_virtual(scenario) == {(r, c) for r in range(3) for c in range(3)}


def test_tile_identify_through_the_cli(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["tile", "--port", "sim://2x2", "--tile", "1,1", "identify", "--seconds", "3"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert out.strip() == "identify: acknowledged by (1, 1)"


@pytest.mark.parametrize("bad", ["nan", "-1", "601", "inf", "x"])
def test_tile_identify_refuses_a_bad_interval_in_one_line(
    bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["tile", "--port", "sim://1x1", "identify", f"--seconds={bad}"])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "argument --seconds" in lines[0], lines[0]
    assert "[0, 600] s" in lines[0], lines[0]
    assert repr(bad) in lines[0], lines[0]


def test_tile_identify_over_a_pty_on_a_second_run() -> None:
    with ServedArray("--array", "2x2") as served:
        for _ in range(2):  # a second client against the same running array
            one = tilenet("tile", "--port", served.port, "--tile", "1,0", "identify")
            assert one.returncode == 0, one.stderr
            assert one.stdout.strip() == "identify: acknowledged by (1, 0)"
        every = tilenet("tile", "--port", served.port, "identify", "--all", "--seconds", "0")
        assert every.returncode == 0, every.stderr
        assert "broadcast to every tile" in every.stdout
