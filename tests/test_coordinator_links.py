"""Pure link judgement of the coordinator (tilenet.coordinator.links)."""

from __future__ import annotations

import pytest

from firmware_proto import messages as m
from firmware_proto.budget import frames_per_second
from firmware_proto.constants import DEFAULT_BAUD
from tilenet.coordinator.links import (
    link_key,
    link_poll_period_s,
    link_verdicts,
    poll_wire_bytes,
)


def _report(up: tuple[bool, bool, bool, bool], yaw: int = 0) -> m.NeighbourReport:
    return m.NeighbourReport(
        yaw=yaw, link_up=up, neighbour=(0xFFFF,) * 4, neighbour_port=(255,) * 4
    )


def test_one_end_down_is_enough_and_edges_are_left_out() -> None:
    # 1×2 array: (0,0)'s E port and (0,1)'s W port are the one link.
    reports = {
        (0, 0): _report((False, True, False, False)),
        (0, 1): _report((False, False, False, False)),
    }
    assert link_verdicts(reports, (1, 2)) == {((0, 0), (0, 1)): False}
    reports[(0, 1)] = _report((False, False, False, True))
    assert link_verdicts(reports, (1, 2)) == {((0, 0), (0, 1)): True}
    # Only one end reporting still yields a verdict for the link.
    assert link_verdicts({(0, 1): _report((False,) * 4)}, (1, 2)) == {((0, 0), (0, 1)): False}


def test_ports_are_turned_into_directions_by_the_tiles_yaw() -> None:
    # (0,0) in a 2×2, mounted a quarter turn CCW (direction = port − yaw): its
    # physical S port faces array E, its physical W port faces array S.
    rep = _report((True, True, True, False), yaw=1)
    verdicts = link_verdicts({(0, 0): rep}, (2, 2))
    assert verdicts == {((0, 0), (0, 1)): True, ((0, 0), (1, 0)): False}


def test_link_key_is_unordered() -> None:
    assert link_key((1, 0), (0, 0)) == link_key((0, 0), (1, 0)) == ((0, 0), (1, 0))


def test_poll_period_respects_the_floor_and_the_link_share() -> None:
    assert link_poll_period_s(4, floor_s=1.0) == 1.0
    pairs = frames_per_second(poll_wire_bytes(), DEFAULT_BAUD)
    period = link_poll_period_s(1024, floor_s=1.0, share=0.05)
    assert period == pytest.approx(1024 / (0.05 * pairs))
    assert period > 1.0
    # The polls of one period take at most the share of the link.
    assert 1024 * poll_wire_bytes() * 10 / DEFAULT_BAUD <= 0.05 * period + 1e-12
    with pytest.raises(ValueError, match="floor_s"):
        link_poll_period_s(4, floor_s=0.0)
    with pytest.raises(ValueError, match="share"):
        link_poll_period_s(4, floor_s=1.0, share=0.0)
