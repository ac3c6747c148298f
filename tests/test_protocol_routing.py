"""Routing: pure decisions, dimension order, fail-over, never back out, hop limit."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

import firmware_proto as fp
from firmware_proto.routing import CARDINAL, next_hop

P = fp.Port
A = fp.tile_address


def ctx(row: int, col: int, up: set[fp.Port] | None = None, **kw: object) -> fp.RouteContext:
    links = frozenset(CARDINAL if up is None else up)
    return fp.RouteContext(A(row, col), links, **kw)  # type: ignore[arg-type]


def msg(dst: int, hops: int = 0, hop_limit: int = 16, src: int = fp.HOST) -> fp.Message:
    return fp.Message(fp.Ping(1), seq=1, src=src, dst=dst, hops=hops, hop_limit=hop_limit)


def test_local_and_own_address_delivered_not_forwarded() -> None:
    c = ctx(1, 1)
    assert fp.route(c, msg(fp.LOCAL), P.E) == fp.RouteDecision(deliver=True)
    assert fp.route(c, msg(A(1, 1)), P.E) == fp.RouteDecision(deliver=True)


def test_broadcast_floods_all_up_links_except_arrival() -> None:
    d = fp.route(ctx(1, 1, {P.N, P.E, P.W}), msg(fp.BROADCAST), P.W)
    assert d.deliver
    assert d.forward == (P.N, P.E)
    d = fp.route(ctx(1, 1), msg(fp.BROADCAST), P.USB)
    assert d.forward == CARDINAL
    d = fp.route(ctx(1, 1), msg(fp.BROADCAST, hops=16, hop_limit=16), P.W)
    assert d.deliver
    assert d.forward == ()
    assert d.drop is fp.DropReason.HOP_LIMIT


def test_x_then_y() -> None:
    assert fp.route(ctx(1, 1), msg(A(3, 4)), None).forward == (P.E,)
    assert fp.route(ctx(1, 4), msg(A(3, 1)), None).forward == (P.W,)
    assert fp.route(ctx(1, 4), msg(A(3, 4)), None).forward == (P.S,)
    assert fp.route(ctx(3, 4), msg(A(0, 4)), None).forward == (P.N,)


def test_fail_over_to_other_dimension_then_detour() -> None:
    assert fp.route(ctx(1, 1, {P.N, P.S, P.W}), msg(A(3, 4)), None).forward == (P.S,)
    # Same row, E cut: a non-productive detour (N first), never the arrival port.
    assert fp.route(ctx(1, 1, {P.N, P.S, P.W}), msg(A(1, 4)), P.W).forward == (P.N,)
    assert fp.route(ctx(1, 1, {P.N, P.S, P.W}), msg(A(1, 4)), P.N).forward == (P.S,)
    d = fp.route(ctx(1, 1, {P.W}), msg(A(1, 4)), P.W)
    assert d.forward == ()
    assert d.drop is fp.DropReason.NO_ROUTE


def test_hop_limit_and_bad_addresses() -> None:
    d = fp.route(ctx(0, 0), msg(A(0, 3), hops=5, hop_limit=5), None)
    assert d.drop is fp.DropReason.HOP_LIMIT
    assert not d.deliver
    assert fp.route(ctx(0, 0, rows=4, cols=4), msg(A(0, 9)), None).drop is fp.DropReason.NO_ROUTE
    assert fp.route(ctx(0, 0), msg(fp.UNASSIGNED), None).drop is fp.DropReason.BAD_ADDRESS
    unassigned = fp.RouteContext(fp.UNASSIGNED, frozenset(CARDINAL))
    assert fp.route(unassigned, msg(A(2, 2)), P.N).drop is fp.DropReason.NOT_ENUMERATED


def test_replies_to_host_go_toward_the_root_then_usb() -> None:
    root = A(0, 0)
    assert fp.route(ctx(2, 3, root=root), msg(fp.HOST), None).forward == (P.W,)
    assert fp.route(ctx(2, 0, root=root), msg(fp.HOST), P.S).forward == (P.N,)
    at_root = ctx(0, 0, root=root, host_attached=True)
    assert fp.route(at_root, msg(fp.HOST), P.E).forward == (P.USB,)
    assert fp.route(at_root, msg(fp.HOST), P.USB).drop is fp.DropReason.NO_ROUTE
    assert fp.route(ctx(2, 3), msg(fp.HOST), None).drop is fp.DropReason.NOT_ENUMERATED


@given(
    me=st.tuples(st.integers(0, 6), st.integers(0, 6)),
    dst=st.tuples(st.integers(0, 6), st.integers(0, 6)),
    up=st.sets(st.sampled_from(CARDINAL)),
    arrival=st.sampled_from([*CARDINAL, P.USB, None]),
)
def test_never_back_out_of_the_arrival_port(
    me: tuple[int, int], dst: tuple[int, int], up: set[fp.Port], arrival: fp.Port | None
) -> None:
    for target in (A(*dst), fp.BROADCAST):
        d = fp.route(ctx(*me, up), msg(target), arrival)
        assert arrival not in d.forward
        assert set(d.forward) <= up


def _walk(
    rows: int,
    cols: int,
    cut: set[frozenset[tuple[int, int]]],
    src: tuple[int, int],
    dst: int,
    lookahead: bool = True,
) -> list[tuple[int, int]] | None:
    """Follow route() hop by hop over a grid with ``cut`` links; the path, or None if dropped."""
    step = {P.N: (-1, 0), P.E: (0, 1), P.S: (1, 0), P.W: (0, -1)}

    def up(r: int, c: int) -> set[fp.Port]:
        out = set()
        for p, (dr, dc) in step.items():
            n = (r + dr, c + dc)
            if 0 <= n[0] < rows and 0 <= n[1] < cols and frozenset({(r, c), n}) not in cut:
                out.add(p)
        return out

    m = msg(dst, hop_limit=4 * (rows + cols))
    here, arrival, path = src, None, [src]
    while True:
        nl = None
        if lookahead:
            nl = {
                p: frozenset(up(here[0] + dr, here[1] + dc))
                for p, (dr, dc) in step.items()
                if p in up(*here)
            }
        c = ctx(*here, up(*here), rows=rows, cols=cols, neighbour_links=nl)
        d = fp.route(c, m, arrival)
        if d.deliver:
            return path
        if not d.forward:
            return None
        (p,) = d.forward
        dr, dc = step[p]
        here = (here[0] + dr, here[1] + dc)
        arrival = fp.opposite(p)
        m = fp.outgoing(m, p)
        path.append(here)


def test_all_links_up_paths_are_x_then_y_and_shortest() -> None:
    for src, dst in itertools.product(itertools.product(range(4), range(4)), repeat=2):
        path = _walk(4, 4, set(), src, A(*dst))
        assert path is not None
        assert path[-1] == dst
        assert len(path) - 1 == abs(src[0] - dst[0]) + abs(src[1] - dst[1])
        turn = next((i for i, (r, c) in enumerate(path) if c == dst[1]), 0)
        assert all(r == src[0] for r, _ in path[: turn + 1])  # columns first


def _all_links(rows: int, cols: int) -> list[frozenset[tuple[int, int]]]:
    out = []
    for r, c in itertools.product(range(rows), range(cols)):
        if c + 1 < cols:
            out.append(frozenset({(r, c), (r, c + 1)}))
        if r + 1 < rows:
            out.append(frozenset({(r, c), (r + 1, c)}))
    return out


@pytest.mark.parametrize(("rows", "cols"), [(4, 4), (5, 3), (2, 6)])
def test_one_cut_link_every_tile_still_reached(rows: int, cols: int) -> None:
    tiles = list(itertools.product(range(rows), range(cols)))
    for link in _all_links(rows, cols):
        for src, dst in itertools.product(tiles, repeat=2):
            path = _walk(rows, cols, {link}, src, A(*dst))
            assert path is not None, (sorted(link), src, dst)
            assert path[-1] == dst
            manhattan = abs(src[0] - dst[0]) + abs(src[1] - dst[1])
            assert len(path) - 1 <= manhattan + 4, (sorted(link), src, dst, path)
            for a, b in itertools.pairwise(path):
                assert frozenset({a, b}) != link


def test_without_lookahead_a_corner_cut_dead_ends_rather_than_backing_out() -> None:
    cut = {frozenset({(0, 0), (1, 0)})}
    assert _walk(4, 4, cut, (0, 1), A(1, 0), lookahead=False) is None
    assert _walk(4, 4, cut, (0, 1), A(1, 0)) == [(0, 1), (1, 1), (1, 0)]


def test_next_hop_direct() -> None:
    assert next_hop(A(0, 0), A(0, 0), frozenset(CARDINAL), None) is None
    assert next_hop(A(0, 0), A(2, 0), frozenset({P.E}), None) is P.E
