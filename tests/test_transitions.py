"""The canonical pose table generalised to every transition by the square's symmetries."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tilenet.aliases import Pose
from tilenet.geometry import ArrayGeometry
from tilenet.pose_table import CanonicalPoseTable, Role, Transition, default_pose_table
from tilenet.regions import RegionId, RegionKind, RegionPartition, UnknownRegionError
from tilenet.transitions import (
    NEUTRAL_POSE,
    SYMMETRIES,
    NotAdjacentError,
    Symmetry,
    TransitionPoseMap,
    TransitionPoses,
    table_symmetry_warnings,
    tile_frame_pose,
)

T = RegionId.tile
S = RegionId.inter_tile
C = RegionId.centre
DEG = math.pi / 180
N_STRIP = S((0, 0), (0, 1))
ROLE_TILE = {Role.NW: (0, 0), Role.NE: (0, 1), Role.SW: (1, 0), Role.SE: (1, 1)}


def mapper(rows: int = 2, cols: int = 2, **kw: object) -> TransitionPoseMap:
    """A pose map over the paper's table as written (φ = polar angle of O_E)."""
    kw.setdefault("table", default_pose_table().with_phi_meaning("polar"))
    return TransitionPoseMap(RegionPartition(ArrayGeometry(rows=rows, cols=cols)), **kw)  # type: ignore[arg-type]


def all_transitions(m: TransitionPoseMap) -> list[tuple[RegionId, RegionId]]:
    return [(a, b) for a in m.partition for b in m.partition.neighbours(a)]


def same_pose(p: Pose, q: Pose) -> bool:
    """Equal poses, with δ compared on the circle and ignored when the tile is flat."""
    if not (math.isclose(p[1], q[1], abs_tol=1e-12) and math.isclose(p[2], q[2])):
        return False
    if p[1] == 0.0:
        return True
    d = (p[0] - q[0]) % (2 * math.pi)
    return min(d, 2 * math.pi - d) < 1e-9


def direction(delta: float) -> np.ndarray:
    return np.array([math.cos(delta), math.sin(delta)])


def centre(m: TransitionPoseMap, rid: RegionId) -> np.ndarray:
    return np.array(m.partition.region(rid).centre)


def tile_xy(m: TransitionPoseMap, tile: tuple[int, int]) -> np.ndarray:
    return np.array(m.partition.geometry.tile_centre(*tile))


CANONICAL = {
    Transition.TILE_TO_INTER_TILE: (T(0, 0), N_STRIP),
    Transition.INTER_TILE_TO_TILE: (N_STRIP, T(0, 0)),
    Transition.INTER_TILE_TO_CENTRE: (N_STRIP, C(0, 0)),
    Transition.CENTRE_TO_INTER_TILE: (C(0, 0), N_STRIP),
}


@pytest.mark.parametrize("transition", list(Transition))
def test_k0_reproduces_the_paper_table(transition: Transition) -> None:
    m = mapper()
    table = default_pose_table().with_phi_meaning("polar")
    poses = m.poses(*CANONICAL[transition])
    assert poses.transition == transition
    assert poses.symmetry == Symmetry(0, False)
    assert dict(poses.roles) == ROLE_TILE
    for role, tile in ROLE_TILE.items():
        expected = table.polar_pose(transition, role)
        got = poses.pose(*tile)
        assert got == pytest.approx(expected), (role, got, expected)


def test_shipped_table_reads_phi_as_plate_tilt() -> None:
    # The shipped default (chosen from the closed-loop results): under the mirror
    # model the polar angle sent is half the table's φ.
    m = TransitionPoseMap(RegionPartition(ArrayGeometry()))
    p = m.poses(C(0, 0), N_STRIP)
    assert p.pose(1, 0) == pytest.approx((225 * DEG, 7.5 * DEG, 90.0))


def test_paper_values_in_degrees_for_k0() -> None:
    m = mapper()
    p = m.poses(C(0, 0), N_STRIP)
    assert p.pose(1, 0) == pytest.approx((225 * DEG, 15 * DEG, 90.0))
    assert p.pose(1, 1) == pytest.approx((315 * DEG, 15 * DEG, 90.0))
    assert p.pose(0, 1) == pytest.approx((180 * DEG, 0.0, 10.0))


def test_reflected_tile_to_strip_is_mirrored() -> None:
    m = mapper()
    # NE tile → N strip: NE must tilt west
    p = m.poses(T(0, 1), N_STRIP)
    assert p.symmetry.reflected
    assert p.symmetry.axis == pytest.approx(math.pi / 2)
    assert p.pose(0, 1) == pytest.approx((math.pi, 25 * DEG, 90.0))
    for tile in [(0, 0), (1, 0), (1, 1)]:
        assert same_pose(p.pose(*tile), NEUTRAL_POSE)
    # N strip → NE tile: NE receives low, NW assists tilting away (west)
    q = m.poses(N_STRIP, T(0, 1))
    assert q.pose(0, 1)[1:] == pytest.approx((0.0, 10.0))
    assert q.pose(0, 0) == pytest.approx((math.pi, 25 * DEG, 90.0))


def test_rotated_tile_to_strip() -> None:
    m = mapper()
    # NE tile → E strip is the k = 0 case turned a quarter clockwise: tilt south
    p = m.poses(T(0, 1), S((0, 1), (1, 1)))
    assert not p.symmetry.reflected
    assert p.pose(0, 1) == pytest.approx((3 * math.pi / 2, 25 * DEG, 90.0))
    # SE tile → S strip: tilt west
    q = m.poses(T(1, 1), S((1, 0), (1, 1)))
    assert q.pose(1, 1) == pytest.approx((math.pi, 25 * DEG, 90.0))


def test_rotations_alone_reach_only_half_the_tile_to_strip_moves() -> None:
    m = mapper()
    moves = [(a, b) for a, b in all_transitions(m) if a.kind == RegionKind.TILE]
    assert len(moves) == 8
    reflected = [mv for mv in moves if m.poses(*mv).symmetry.reflected]
    assert len(reflected) == 4


@pytest.mark.parametrize("meaning", ["polar", "plate_tilt"])
@pytest.mark.parametrize("plate_model", ["mirror", "paper"])
def test_phi_meaning_is_respected(meaning: str, plate_model: str) -> None:
    table = default_pose_table().with_phi_meaning(meaning)  # type: ignore[arg-type]
    m = mapper(table=table, plate_model=plate_model)
    phi = m.poses(T(1, 1), S((0, 1), (1, 1))).pose(1, 1)[1]
    halved = meaning == "plate_tilt" and plate_model == "mirror"
    assert phi == pytest.approx(25 * DEG / (2 if halved else 1))


def test_plate_model_defaults_to_the_array_geometry() -> None:
    geom = ArrayGeometry().model_copy(
        update={"tile": ArrayGeometry().tile.model_copy(update={"plate_model": "paper"})}
    )
    table = default_pose_table().with_phi_meaning("plate_tilt")
    m = TransitionPoseMap(RegionPartition(geom), table)
    assert m.plate_model == "paper"
    assert m.poses(T(0, 0), N_STRIP).pose(0, 0)[1] == pytest.approx(25 * DEG)


def test_every_transition_on_3x3_has_a_pose_set() -> None:
    m = mapper(3, 3)
    moves = all_transitions(m)
    # 5×5 lattice: 40 adjacencies, each both ways
    assert len(moves) == 80
    for a, b in moves:
        p = m.poses(a, b)
        assert len(dict(p.items())) == 9
        assert len(p.roles) == 4
        block_tiles = set(p.roles.values())
        assert set(a.tiles) <= block_tiles
        assert set(b.tiles) <= block_tiles
        for tile, pose in p.items():
            if tile not in block_tiles:
                assert pose == NEUTRAL_POSE
            assert 0 <= pose[0] < 2 * math.pi
        arr = p.as_array()
        assert arr.shape == (3, 3, 3)
        assert arr[2, 2].tolist() == pytest.approx(list(p.pose(2, 2)))


@pytest.mark.parametrize(("rows", "cols"), [(2, 2), (3, 3), (1, 4), (4, 1), (2, 5), (5, 3)])
def test_acting_tiles_tilt_the_right_way(rows: int, cols: int) -> None:
    m = mapper(rows, cols)
    for a, b in all_transitions(m):
        p = m.poses(a, b)
        if p.transition == Transition.TILE_TO_INTER_TILE:
            (tile,) = a.tiles
            delta, phi, _ = p.pose(*tile)
            assert phi > 0
            want = centre(m, b) - tile_xy(m, tile)
            assert direction(delta) @ want == pytest.approx(np.linalg.norm(want))
            # nobody else tilts
            assert all(q[1] == 0 for t, q in p.items() if t != tile)
        elif p.transition == Transition.INTER_TILE_TO_TILE:
            (receiver,) = b.tiles
            (assist,) = set(a.tiles) - {receiver}
            assert p.pose(*receiver)[1:] == (0.0, 10.0)
            delta, phi, _ = p.pose(*assist)
            away = tile_xy(m, assist) - tile_xy(m, receiver)
            assert phi > 0
            assert direction(delta) @ away == pytest.approx(np.linalg.norm(away))
        elif p.transition == Transition.INTER_TILE_TO_CENTRE:
            for tile in b.tiles:
                delta, phi, _ = p.pose(*tile)
                assert phi > 0
                assert direction(delta) @ (centre(m, b) - tile_xy(m, tile)) > 0
        else:
            near = set(b.tiles)
            for tile in a.tiles:
                delta, phi, r = p.pose(*tile)
                if tile in near:
                    assert (phi, r) == (0.0, 10.0)
                else:
                    assert phi > 0
                    assert direction(delta) @ (centre(m, a) - tile_xy(m, tile)) < 0


def test_either_block_serves_a_strip() -> None:
    m = mapper(3, 3)
    for a, b in all_transitions(m):
        if RegionKind.CENTRE in (a.kind, b.kind):
            continue
        strip = a if a.kind == RegionKind.INTER_TILE else b
        blocks = m.blocks_for(a, b)
        assert len(blocks) == 2
        results = [m.poses_in_block(a, b, blk) for blk in blocks]
        for tile in strip.tiles:
            assert same_pose(results[0].pose(*tile), results[1].pose(*tile))
        for res in results:
            for tile, pose in res.items():
                if tile not in strip.tiles:
                    assert same_pose(pose, NEUTRAL_POSE), (a, b, tile, pose)


def test_block_must_contain_the_pair() -> None:
    m = mapper(3, 3)
    with pytest.raises(ValueError, match="does not contain"):
        m.poses_in_block(T(0, 0), S((0, 0), (0, 1)), (1, 1))


def test_strip_on_an_edge_uses_the_block_on_the_array() -> None:
    m = mapper(3, 3)
    south_edge = S((2, 0), (2, 1))
    p = m.poses(T(2, 0), south_edge)
    assert p.block == (1, 0)
    assert len(p.roles) == 4


@pytest.mark.parametrize(("rows", "cols"), [(1, 4), (4, 1), (1, 2)])
def test_single_row_or_column_arrays(rows: int, cols: int) -> None:
    m = mapper(rows, cols)
    moves = all_transitions(m)
    assert moves
    for a, b in moves:
        p = m.poses(a, b)
        assert len(p.roles) == 2
        assert set(p.roles.values()) == set((a if a.kind == "INTER_TILE" else b).tiles)
        assert len(dict(p.items())) == rows * cols


def _array_symmetry(n: int, g: Symmetry, rid: RegionId) -> RegionId:
    """Image of a region under g about the centre of an n×n array's lattice."""
    c = n - 1  # lattice is (2n − 1)², centre index n − 1
    x, y = g.apply((rid.j - c, c - rid.i))
    return RegionId(c - y, x + c)


@given(g=st.sampled_from(SYMMETRIES), n=st.integers(2, 4), data=st.data())
def test_mapping_is_equivariant_under_array_symmetries(
    g: Symmetry, n: int, data: st.DataObject
) -> None:
    m = mapper(n, n)
    a, b = data.draw(st.sampled_from(all_transitions(m)))
    ga, gb = _array_symmetry(n, g, a), _array_symmetry(n, g, b)
    p, q = m.poses(a, b), m.poses(ga, gb)
    assert p.transition == q.transition
    for tile, pose in p.items():
        gt = _array_symmetry(n, g, RegionId.tile(*tile)).tiles[0]
        mapped = (g.apply_delta(pose[0]), pose[1], pose[2])
        assert same_pose(q.pose(*gt), mapped), (a, b, g, tile, pose, q.pose(*gt))


@given(g=st.sampled_from(SYMMETRIES), delta=st.floats(-10, 10))
def test_delta_map_matches_point_map(g: Symmetry, delta: float) -> None:
    # a direction's image under g, via a far point, must be g(δ)
    far = (round(1e6 * math.cos(delta)), round(1e6 * math.sin(delta)))
    x, y = g.apply(far)
    assert direction(g.apply_delta(delta)) == pytest.approx(np.array([x, y]) / 1e6, abs=1e-5)


def test_symmetries_are_the_eight_distinct_ones() -> None:
    images = {tuple(g.apply(p) for p in [(1, 0), (0, 1)]) for g in SYMMETRIES}
    assert len(images) == 8
    reflections = [g for g in SYMMETRIES if g.reflected]
    assert sorted(g.axis for g in reflections) == pytest.approx(  # type: ignore[type-var]
        [0, math.pi / 4, math.pi / 2, 3 * math.pi / 4]
    )
    for g in reflections:
        assert g.axis is not None
        assert g.apply_delta(0.3) == pytest.approx((2 * g.axis - 0.3) % (2 * math.pi))


@pytest.mark.parametrize(
    ("a", "b"),
    [
        (T(0, 0), C(0, 0)),  # diagonal: corner contact only
        (T(0, 0), T(0, 1)),
        (T(0, 0), T(0, 0)),
        (S((0, 0), (0, 1)), S((0, 0), (1, 0))),
        (T(0, 0), S((1, 0), (1, 1))),
    ],
)
def test_non_adjacent_transition_is_a_typed_error(a: RegionId, b: RegionId) -> None:
    m = mapper()
    with pytest.raises(NotAdjacentError) as info:
        m.poses(a, b)
    assert info.value.current == a
    assert info.value.next == b
    assert set(info.value.expected) == set(m.partition.neighbours(a))


def test_unknown_region_is_a_typed_error() -> None:
    with pytest.raises(UnknownRegionError):
        mapper().poses(T(0, 0), S((0, 0), (0, 5)))


def test_results_are_cached_and_immutable() -> None:
    m = mapper()
    p = m.poses(T(0, 0), N_STRIP)
    assert m.poses(T(0, 0), N_STRIP) is p
    assert isinstance(p, TransitionPoses)
    with pytest.raises(IndexError):
        p.pose(2, 0)


def test_tile_frame_pose() -> None:
    assert tile_frame_pose((0.0, 0.2, 90.0), math.pi / 2) == pytest.approx(
        (3 * math.pi / 2, 0.2, 90.0)
    )


def test_paper_table_has_no_symmetry_warnings() -> None:
    assert table_symmetry_warnings(default_pose_table()) == []


def test_edited_table_symmetry_warnings() -> None:
    table = default_pose_table()
    data = table.model_dump()
    data["tile_to_inter_tile"]["NW"]["delta_deg"] = 30.0  # tilts off the strip's line
    data["tile_to_inter_tile"]["SE"]["phi_deg"] = 10.0  # far tile not flat
    data["inter_tile_to_centre"]["NE"]["delta_deg"] = 200.0  # breaks the E-W mirror
    edited = CanonicalPoseTable.model_validate(data)
    warnings = table_symmetry_warnings(edited)
    assert any("tile_to_inter_tile: NW" in w for w in warnings)
    assert any("tile_to_inter_tile: SE" in w for w in warnings)
    assert any(w.startswith("inter_tile_to_centre: NE") for w in warnings)
    assert not any("centre_to_inter_tile" in w for w in warnings)
