"""Region partition of tile arrays and point → region lookup."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tilenet.geometry import ArrayGeometry
from tilenet.regions import (
    RegionId,
    RegionKind,
    RegionPartition,
    UnknownRegionError,
)

D = 261.0
EW = 150.0
GAP = D - EW


def partition(rows: int = 2, cols: int = 2, **kw: float) -> RegionPartition:
    return RegionPartition(ArrayGeometry(rows=rows, cols=cols, **kw))


def kinds(p: RegionPartition) -> dict[RegionKind, int]:
    out = dict.fromkeys(RegionKind, 0)
    for r in p.regions():
        out[r.kind] += 1
    return out


def test_2x2_partition_has_the_paper_regions() -> None:
    p = partition()
    assert len(p) == 9
    assert kinds(p) == {RegionKind.TILE: 4, RegionKind.INTER_TILE: 4, RegionKind.CENTRE: 1}
    nw = p.region(RegionId.tile(0, 0))
    assert nw.bounds == (-205.5, -55.5, 55.5, 205.5)
    assert nw.centre == (-130.5, 130.5)
    north_strip = p.region("INTER_TILE((0,0),(0,1))")
    assert north_strip.bounds == (-55.5, 55.5, 55.5, 205.5)
    assert north_strip.tiles == ((0, 0), (0, 1))
    west_strip = p.region("INTER_TILE((0,0),(1,0))")
    assert west_strip.size == (EW, GAP)
    centre = p.region(RegionId.centre(0, 0))
    assert centre.bounds == (-55.5, 55.5, -55.5, 55.5)
    assert centre.tiles == ((0, 0), (0, 1), (1, 0), (1, 1))
    assert p.outline == (-205.5, 205.5, -205.5, 205.5)


def test_5x3_partition_counts_sizes_and_cover() -> None:
    p = partition(5, 3)
    assert p.lattice_shape == (9, 5)
    # tiles 5·3, strips 5·2 (east-west) + 4·3 (north-south), centres 4·2
    assert kinds(p) == {RegionKind.TILE: 15, RegionKind.INTER_TILE: 22, RegionKind.CENTRE: 8}
    expected_size = {
        RegionKind.TILE: {(EW, EW)},
        RegionKind.INTER_TILE: {(GAP, EW), (EW, GAP)},
        RegionKind.CENTRE: {(GAP, GAP)},
    }
    area = 0.0
    for r in p.regions():
        w, h = r.size
        assert (round(w, 9), round(h, 9)) in expected_size[r.kind], r
        area += w * h
        # every region's centre looks up to itself
        assert p.region_at(*r.centre) == r.id
        assert len(r.tiles) == {"TILE": 1, "INTER_TILE": 2, "CENTRE": 4}[r.kind]
    x0, x1, y0, y1 = p.outline
    assert area == pytest.approx((x1 - x0) * (y1 - y0))
    # tile centres of the geometry are the TILE regions' centres
    for row in range(5):
        for col in range(3):
            assert p.region(RegionId.tile(row, col)).centre == pytest.approx(
                p.geometry.tile_centre(row, col)
            )


def test_paper_targets_land_on_se_and_nw_tiles() -> None:
    p = partition()
    assert p.region_at(150.5, -110.5) == RegionId.tile(1, 1)
    assert p.region_at(-155.5, 115.5) == RegionId.tile(0, 0)


def test_off_array_points_are_none() -> None:
    p = partition()
    for x, y in [(205.6, 0.0), (0.0, -205.6), (-1e9, 0.0), (math.nan, 0.0), (0.0, math.inf)]:
        assert p.region_at(x, y) is None
    assert p.regions_at([[300.0, 0.0], [0.0, 0.0]]) == [None, RegionId.centre(0, 0)]
    assert p.lattice_at([[300.0, 0.0], [math.nan, 1.0]]).tolist() == [[-1, -1], [-1, -1]]


def test_boundaries_prefer_tile_then_strip() -> None:
    p = partition()
    # tile/strip edge at x = -55.5 inside the north row → tile
    assert p.region_at(-55.5, 130.5) == RegionId.tile(0, 0)
    # strip/centre edge at y = 55.5 → the strip
    assert p.region_at(0.0, 55.5) == RegionId.inter_tile((0, 0), (0, 1))
    # the array's own outer edges are on the array
    assert p.region_at(205.5, -205.5) == RegionId.tile(1, 1)
    assert p.region_at(-205.5, 205.5) == RegionId.tile(0, 0)


@given(
    rows=st.integers(1, 6),
    cols=st.integers(1, 6),
    fx=st.floats(-0.1, 1.1),
    fy=st.floats(-0.1, 1.1),
)
def test_lookup_agrees_with_bounds_and_vector_form(
    rows: int, cols: int, fx: float, fy: float
) -> None:
    p = partition(rows, cols)
    x0, x1, y0, y1 = p.outline
    x, y = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
    rid = p.region_at(x, y)
    inside = x0 <= x <= x1 and y0 <= y <= y1
    assert (rid is not None) == inside
    if rid is not None:
        assert p.region(rid).contains(x, y)
        # no other region contains the point in its interior
        for other in p.regions():
            bx0, bx1, by0, by1 = other.bounds
            if other.id != rid:
                assert not (bx0 < x < bx1 and by0 < y < by1)
    vec = p.lattice_at(np.array([[x, y]]))[0]
    assert tuple(vec) == ((-1, -1) if rid is None else (rid.i, rid.j))


def test_vectorised_lookup_keeps_shape() -> None:
    p = partition(3, 3)
    pts = np.array([[[0.0, 0.0], [261.0, 261.0]], [[130.5, 0.0], [1e4, 0.0]]])
    out = p.lattice_at(pts)
    assert out.shape == (2, 2, 2)
    assert out.tolist() == [[[2, 2], [0, 4]], [[2, 3], [-1, -1]]]
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        p.lattice_at(np.zeros((4, 3)))


def test_ids_round_trip_and_kinds_on_5x3() -> None:
    p = partition(5, 3)
    seen = set()
    for rid in p:
        text = str(rid)
        assert RegionId.parse(text) == rid
        assert text.startswith(rid.kind.value + "(")
        seen.add(text)
    assert len(seen) == len(p)
    assert str(RegionId.inter_tile((2, 1), (1, 1))) == "INTER_TILE((1,1),(2,1))"
    assert str(RegionId.centre(3, 1)) == "CENTRE(3,1)"
    assert RegionId.parse(" INTER_TILE( (0,0), (0,1) ) ") == RegionId(0, 1)


@pytest.mark.parametrize("text", ["TILE(0)", "CORNER(0,0)", "INTER_TILE((0,0),(1,1))", ""])
def test_bad_region_text_is_a_typed_error(text: str) -> None:
    with pytest.raises(UnknownRegionError) as info:
        RegionId.parse(text)
    assert info.value.region == text
    assert "expected" in str(info.value)


def test_region_not_on_this_array() -> None:
    p = partition()
    with pytest.raises(UnknownRegionError, match="2×2"):
        p.region(RegionId.tile(2, 0))
    assert RegionId.tile(2, 0) not in p


def test_neighbours_are_edge_adjacent_only() -> None:
    p = partition(3, 3)
    # interior tile: four strips, never a centre
    tile = RegionId.tile(1, 1)
    assert {p.region(n).kind for n in p.neighbours(tile)} == {RegionKind.INTER_TILE}
    assert len(p.neighbours(tile)) == 4
    # corner tile: two strips
    assert len(p.neighbours(RegionId.tile(0, 0))) == 2
    # a strip: two tiles and two centres (interior) or one centre (edge)
    strip = RegionId.inter_tile((1, 0), (1, 1))
    assert sorted(p.region(n).kind for n in p.neighbours(strip)) == [
        "CENTRE",
        "CENTRE",
        "TILE",
        "TILE",
    ]
    edge_strip = RegionId.inter_tile((0, 0), (0, 1))
    assert len(p.neighbours(edge_strip)) == 3
    assert not RegionId.tile(0, 0).is_adjacent(RegionId.centre(0, 0))


def test_single_row_array_has_no_centres() -> None:
    p = partition(1, 4)
    assert kinds(p) == {RegionKind.TILE: 4, RegionKind.INTER_TILE: 3, RegionKind.CENTRE: 0}
    assert p.region_at(0.0, 0.0) == RegionId.inter_tile((0, 1), (0, 2))
    assert p.region_at(0.0, EW / 2 + 1) is None


def test_regions_touching_dead_tiles() -> None:
    p = partition(3, 3)
    touched = p.regions_touching([(1, 1)])
    # its tile, four strips, four centres
    assert len(touched) == 9
    assert RegionId.tile(1, 1) in touched
    assert RegionId.tile(0, 1) not in touched
    assert all((1, 1) in rid.tiles for rid in touched)
    with pytest.raises(UnknownRegionError):
        p.regions_touching([(3, 0)])


def test_custom_geometry_changes_bounds() -> None:
    p = partition(2, 3, spacing=300.0)
    strip = p.region(RegionId.inter_tile((0, 1), (0, 2)))
    assert strip.size == pytest.approx((150.0, 150.0))
    assert strip.centre == pytest.approx((150.0, 150.0))
    assert p.region_at(150.0, 150.0) == strip.id
