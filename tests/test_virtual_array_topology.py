"""The host's judgement of discovered links (pure: tilenet.host.build_topology)."""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import UNASSIGNED, Port, tile_address
from tilenet.host import LinkStatus, build_topology

U = UNASSIGNED


def _report(
    yaw: int, up: tuple[bool, ...], nb: tuple[int, ...], nb_port: tuple[int, ...]
) -> m.NeighbourReport:
    return m.NeighbourReport(yaw, up, nb, nb_port, (False,) * 4)


A, B = tile_address(0, 0), tile_address(0, 1)


def test_a_consistent_pair_is_ok_and_the_rest_is_edge() -> None:
    reports = {
        (0, 0): _report(0, (False, True, False, False), (U, B, U, U), (255, 3, 255, 255)),
        (0, 1): _report(0, (False, False, False, True), (U, U, U, A), (255, 255, 255, 1)),
    }
    topo = build_topology((0, 0), reports)
    assert topo.grid == (1, 2)  # inferred from what answered
    assert topo.complete
    assert topo.tiles[(0, 0)].links[Port.E].status is LinkStatus.OK
    assert topo.tiles[(0, 0)].links[Port.N].status is LinkStatus.EDGE


def test_peer_port_facing_the_wrong_way_is_miswired() -> None:
    # (0, 1) hears (0, 0) on its S port although it is mounted straight: S faces array S.
    reports = {
        (0, 0): _report(0, (False, True, False, False), (U, B, U, U), (255, 2, 255, 255)),
        (0, 1): _report(0, (False, False, True, False), (U, U, A, U), (255, 255, 1, 255)),
    }
    topo = build_topology((0, 0), reports, grid=(1, 2))
    bad = {(rc, rec.port) for rc, rec in topo.miswired}
    assert bad == {((0, 0), Port.E), ((0, 1), Port.S)}
    assert not topo.complete


def test_expected_neighbour_silent_is_down_and_absent_tile_missing() -> None:
    reports = {(0, 0): _report(0, (False,) * 4, (U,) * 4, (255,) * 4)}
    topo = build_topology((0, 0), reports, grid=(2, 1))
    assert topo.missing == ((1, 0),)
    assert [(rc, rec.port) for rc, rec in topo.down] == [((0, 0), Port.S)]
    doc = topo.to_dict()
    assert doc["missing"] == [[1, 0]]
    assert doc["down"] == [[0, 0, "S"]]
    assert doc["complete"] is False
