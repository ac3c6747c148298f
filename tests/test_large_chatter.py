"""Change-driven link chatter (issue 14, docs/large_arrays.md) against the periodic §9.4 one.

In virtual time on a 2×3 array: at rest, ``chatter="change"`` sends only
keep-alives (and the slow LinkState refresh) yet no link ever goes down; a pose
change still reaches the neighbours within one housekeeping period; a cut
cable is declared down by both ends within ``link_timeout + neighbour_period``
in either mode (the figures the report gives). The periodic default is
unchanged: NeighbourPose every 0.5 s and LinkState every 1 s on every link.
"""

from __future__ import annotations

import asyncio

import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.addresses import Port
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.agent import AgentConfig

ROWS, COLS = 2, 3


def _count_frames(va: VirtualArray, rc: tuple[int, int]) -> dict[str, int]:
    """Wrap tile ``rc``'s receive path to count NeighbourPose / LinkState frames."""
    agent = va.agent(*rc)
    counts = {"NeighbourPose": 0, "LinkState": 0, "other": 0}
    original = agent._on_message

    def on_message(ps: object, msg: fp.Message, now: float) -> None:
        name = type(msg.body).__name__
        counts[name if name in counts else "other"] += 1
        original(ps, msg, now)  # type: ignore[arg-type]

    agent._on_message = on_message  # type: ignore[method-assign]
    return counts


def _rest_counts(agent_cfg: AgentConfig, seconds: float) -> tuple[dict[str, int], int]:
    async def main() -> tuple[dict[str, int], int]:
        va = VirtualArray(ROWS, COLS, VirtualArrayConfig(agent=agent_cfg))
        async with va, Host(va.host) as host:
            await enumerate_array(host, ROWS, COLS)
            await asyncio.sleep(3.0)  # past enumeration's announcements
            counts = _count_frames(va, (0, 1))  # three neighbours: W, E, S
            downs = 0
            loop = asyncio.get_running_loop()
            end = loop.time() + seconds
            while loop.time() < end:
                await asyncio.sleep(0.25)
                downs += sum(len(a.state.links_up) < _degree(rc) for rc, a in va.tiles())
        return counts, downs

    return run_virtual(main)


def _degree(rc: tuple[int, int]) -> int:
    r, c = rc
    return (r > 0) + (r < ROWS - 1) + (c > 0) + (c < COLS - 1)


def test_periodic_chatter_is_unchanged_by_default() -> None:
    counts, downs = _rest_counts(AgentConfig(), 20.0)
    assert downs == 0
    # 3 links × 2 NeighbourPose/s × 20 s, and 3 × 1 LinkState/s × 20 s (± a period's worth).
    assert abs(counts["NeighbourPose"] - 120) <= 6
    assert abs(counts["LinkState"] - 60) <= 3


def test_change_driven_chatter_at_rest_is_keep_alives_and_links_stay_up() -> None:
    cfg = AgentConfig.change_driven(2.0)
    counts, downs = _rest_counts(cfg, 20.0)
    assert downs == 0
    # Keep-alive every 2.0–2.5 s on each of 3 links; LinkState every 10 s.
    assert 3 * 20 / 2.5 - 3 <= counts["NeighbourPose"] <= 3 * 20 / 2.0 + 3
    assert counts["LinkState"] <= 3 * (20 / 10 + 1)
    assert counts["other"] == 0


def test_change_driven_chatter_announces_a_pose_change_within_a_period() -> None:
    async def main() -> tuple[float, float]:
        cfg = VirtualArrayConfig(agent=AgentConfig.change_driven(5.0))
        va = VirtualArray(ROWS, COLS, cfg)
        async with va, Host(va.host) as host:
            await enumerate_array(host, ROWS, COLS)
            await asyncio.sleep(6.0)
            loop = asyncio.get_running_loop()
            neighbour = va.agent(0, 0).state.neighbours
            t0 = loop.time()
            await host.request(m.SetPose(0.3, 0.12, 85.0), fp.tile_address(0, 1))
            while True:  # until (0, 0) holds (0, 1)'s new target
                await asyncio.sleep(0.01)
                entry = neighbour.entries.get(Port.E)
                if entry is not None and entry.target == pytest.approx((0.3, 0.12, 85.0)):
                    break
            return loop.time() - t0, cfg.agent.neighbour_period

    latency, period = run_virtual(main)
    assert latency <= period + 0.05


@pytest.mark.parametrize(
    "agent_cfg", [AgentConfig(), AgentConfig.change_driven(2.0)], ids=["periodic", "change"]
)
def test_a_cut_cable_is_noticed_within_link_timeout_plus_a_period(agent_cfg: AgentConfig) -> None:
    async def main() -> float:
        va = VirtualArray(ROWS, COLS, VirtualArrayConfig(agent=agent_cfg))
        async with va, Host(va.host) as host:
            await enumerate_array(host, ROWS, COLS)
            await asyncio.sleep(4.0)
            loop = asyncio.get_running_loop()
            a, b = va.agent(0, 1).state, va.agent(0, 2).state
            t0 = loop.time()
            va.cut((0, 1), (0, 2))
            while Port.E in a.links_up or Port.W in b.links_up:
                await asyncio.sleep(0.01)
                assert loop.time() - t0 < 30.0
            return loop.time() - t0

    noticed = run_virtual(main)
    # Heard last at or before the cut; declared down at the first housekeeping past
    # link_timeout after that.
    assert noticed <= agent_cfg.link_timeout + agent_cfg.neighbour_period + 0.05


def test_large_arrays_default_to_change_driven_chatter() -> None:
    assert VirtualArray(16, 16).config.agent.chatter == "periodic"
    assert VirtualArray(17, 16).config.agent.chatter == "change"
    keep = VirtualArrayConfig(change_chatter_above=None)
    assert VirtualArray(17, 16, keep).config.agent.chatter == "periodic"
    explicit = VirtualArrayConfig(agent=AgentConfig(heartbeat_timeout=1.0))
    assert VirtualArray(17, 16, explicit).config.agent.chatter == "periodic"


def test_change_driven_config_rejects_a_timeout_shorter_than_the_keep_alive() -> None:
    with pytest.raises(ValueError, match="keepalive_period"):
        AgentConfig(chatter="change", keepalive_period=2.0, link_timeout=2.2)
