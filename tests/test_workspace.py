"""Workspace analysis: α/β by hand, material checks, reduced vs naive α_max, pulling taut,
and the strain margin that lets the paper's saturated pose table pass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import phi_radially_symmetric, saturate_pose
from tilenet.pose_table import Role, Transition, default_pose_table
from tilenet.regions import RegionPartition
from tilenet.transitions import TransitionPoseMap
from tilenet.workspace import (
    DIAGONAL_CORNERS,
    EDGE_CORNERS,
    MaterialViolation,
    alpha,
    alpha_beta_max,
    alpha_beta_max_naive,
    beta,
    check_material,
    flat_r_range,
    pair_violation,
    pulling_taut,
    radially_symmetric_poses,
    sweep_workspace,
    taut_optimum,
)

D, EW = 261.0, 150.0
PAPER = TileGeometry(plate_model="paper")
ROLE_TILES = {Role.NW: (0, 0), Role.NE: (0, 1), Role.SW: (1, 0), Role.SE: (1, 1)}


def test_flat_equal_height_alpha_is_gap() -> None:
    flat = NEUTRAL_POSE
    for offset in EDGE_CORNERS:
        assert float(alpha(flat, flat, offset)) == pytest.approx(D - EW)
    for offset in DIAGONAL_CORNERS:
        assert float(beta(flat, flat, offset)) == pytest.approx(math.sqrt(2) * (D - EW))
    # Both plate models agree when flat at δ = 0.
    assert float(alpha(flat, flat, tile=PAPER)) == pytest.approx(D - EW)


def test_flat_different_heights() -> None:
    a = float(alpha((0.0, 0.0, 10.0), (2.0, 0.0, 110.0), (0, 1), spacing=300.0))
    assert a == pytest.approx(math.hypot(300 - EW, 100.0))
    b = float(beta((0.0, 0.0, 10.0), (0.0, 0.0, 40.0), (1, -1), spacing=300.0))
    assert b == pytest.approx(math.sqrt(2 * (300 - EW) ** 2 + 30.0**2))


def test_tilting_away_tightens_and_toward_slackens() -> None:
    flat = NEUTRAL_POSE
    away = float(alpha(flat, (0.0, 0.1, 90.0), (0, 1)))  # east tile tilts east
    toward = float(alpha(flat, (math.pi, 0.1, 90.0), (0, 1)))
    assert toward < D - EW < away


def test_alpha_is_symmetric_under_role_swap() -> None:
    rng = np.random.default_rng(7)
    pa = np.stack(
        [rng.uniform(0, 6.28, 50), rng.uniform(0, 0.25, 50), rng.uniform(20, 120, 50)], -1
    )
    pb = pa[::-1]
    for (drow, dcol), fn in [((0, 1), alpha), ((1, 0), alpha), ((1, 1), beta), ((1, -1), beta)]:
        for tile in (TileGeometry(), PAPER):
            np.testing.assert_allclose(
                fn(pa, pb, (drow, dcol), tile=tile), fn(pb, pa, (-drow, -dcol), tile=tile)
            )
    with pytest.raises(ValueError, match="edge offset"):
        alpha(pa, pb, (1, 1))


def test_reduced_alpha_beta_max_equals_naive() -> None:
    poses = radially_symmetric_poses(n_r=7, n_phi=3, n_delta=8)
    spacings = [170.0, 261.0, 350.0]
    for tile in (TileGeometry(), PAPER):
        poses_t = radially_symmetric_poses(tile, n_r=7, n_phi=3, n_delta=8)
        reduced = alpha_beta_max(spacings, poses_t, tile)
        naive = alpha_beta_max_naive(spacings, poses_t, tile)
        np.testing.assert_allclose(reduced.alpha_max, naive.alpha_max, rtol=1e-12)
        np.testing.assert_allclose(reduced.beta_max, naive.beta_max, rtol=1e-12)
    # The grid's corners reach further than flat plates, and further with D.
    res = alpha_beta_max(spacings, poses)
    assert np.all(res.alpha_max > np.array(spacings) - EW)
    assert np.all(np.diff(res.alpha_max) > 0)
    # The paper's observation: α_max dominates β_max/√2, so L_min = α_max.
    np.testing.assert_allclose(res.l_min, res.alpha_max)


def test_radially_symmetric_grid_is_reachable_and_symmetric() -> None:
    poses = radially_symmetric_poses(n_r=9, n_phi=4, n_delta=12)
    sat = saturate_pose(poses[:, 0], poses[:, 1], poses[:, 2])
    assert not sat.saturated.any()
    assert sat.ok.all()
    with pytest.raises(ValueError, match="multiple of 4"):
        radially_symmetric_poses(n_delta=10)


def test_sweep_marks_the_radially_symmetric_subset() -> None:
    sweep = sweep_workspace(n_delta=36, n_phi=12, n_r=10)
    assert sweep.in_rs.any()
    assert (~sweep.in_rs).any()
    radii, index = np.unique(sweep.poses[:, 2], return_inverse=True)
    limit = phi_radially_symmetric(radii)[index]
    assert np.all(sweep.poses[sweep.in_rs, 1] <= limit[sweep.in_rs] + 1e-12)
    assert np.all(sweep.poses[~sweep.in_rs, 1] > limit[~sweep.in_rs])
    np.testing.assert_allclose(np.linalg.norm(sweep.points, axis=-1), sweep.poses[:, 2])
    assert flat_r_range() == pytest.approx((0.0, 131.557), abs=1e-3)


# --- whole-array and pairwise checks ------------------------------------------------------


def _flat(rows: int, cols: int, r: float = 90.0) -> np.ndarray:
    poses = np.zeros((rows, cols, 3))
    poses[..., 2] = r
    return poses


def test_check_material_names_every_violating_pair() -> None:
    arr = ArrayGeometry(rows=2, cols=3, material_length=100.0, strain_margin=0.0)
    found = check_material(_flat(2, 3), arr)
    alphas = [(v.tile_a, v.tile_b) for v in found if v.kind == "alpha"]
    betas = [(v.tile_a, v.tile_b) for v in found if v.kind == "beta"]
    assert sorted(alphas) == [
        ((0, 0), (0, 1)), ((0, 0), (1, 0)), ((0, 1), (0, 2)), ((0, 1), (1, 1)),
        ((0, 2), (1, 2)), ((1, 0), (1, 1)), ((1, 1), (1, 2)),
    ]  # fmt: skip
    assert sorted(betas) == [((0, 0), (1, 1)), ((0, 1), (1, 0)), ((0, 1), (1, 2)), ((0, 2), (1, 1))]
    v = found[0]
    assert v.value == pytest.approx(111.0)
    assert v.limit == 100.0
    assert v.nominal == 100.0
    assert v.strain == pytest.approx(0.11)
    assert "exceeds 100.0 mm" in str(v)
    # With the default L = 150 flat tiles are fine.
    assert check_material(_flat(2, 3), ArrayGeometry(rows=2, cols=3)) == []


def test_margin_scales_the_limits() -> None:
    arr = ArrayGeometry(material_length=100.0, strain_margin=0.12)
    found = check_material(_flat(2, 2), arr)
    # α = 111 ≤ 112 passes; β = 156.98 > √2·112 = 158.39 does not fail either.
    assert found == []
    tight = ArrayGeometry(material_length=100.0, strain_margin=0.10)
    kinds = sorted(v.kind for v in check_material(_flat(2, 2), tight))
    assert kinds == ["alpha"] * 4 + ["beta"] * 2


def test_pair_violation_matches_the_array_check() -> None:
    rng = np.random.default_rng(8)
    arr = ArrayGeometry(rows=3, cols=3, strain_margin=0.0).with_yaws({(1, 1): 1, (2, 0): 3})
    for _ in range(20):
        poses = np.stack(
            [
                rng.uniform(0, 6.28, (3, 3)),
                rng.uniform(0, 0.25, (3, 3)),
                rng.uniform(10, 125, (3, 3)),
            ],
            -1,
        )
        expected = {(v.tile_a, v.tile_b): v for v in check_material(poses, arr)}
        got: dict[tuple[tuple[int, int], tuple[int, int]], MaterialViolation] = {}
        for r in range(3):
            for c in range(3):
                for off in [(0, 1), (1, 0), (1, 1), (1, -1)]:
                    rb, cb = r + off[0], c + off[1]
                    if 0 <= rb < 3 and 0 <= cb < 3:
                        v = pair_violation(poses[r, c], poses[rb, cb], off, arr, (r, c))
                        w = pair_violation(
                            poses[rb, cb], poses[r, c], (-off[0], -off[1]), arr, (rb, cb)
                        )
                        assert (v is None) == (w is None)
                        if v is not None:
                            assert w is not None
                            assert w.value == pytest.approx(v.value)
                            got[(v.tile_a, v.tile_b)] = v
        assert got.keys() == expected.keys()
        for key, v in got.items():
            assert v.value == pytest.approx(expected[key].value)
            assert v.kind == expected[key].kind


def test_bad_inputs_to_checks() -> None:
    arr = ArrayGeometry()
    poses = _flat(2, 2)
    poses[1, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite poses at tiles \[\(1, 0\)\]"):
        check_material(poses, arr)
    with pytest.raises(ValueError, match="neighbour"):
        pair_violation((0, 0, 90), (0, 0, 90), (0, 2), arr)
    with pytest.raises(ValueError, match="finite"):
        pair_violation((0, 0, 90), (0, np.inf, 90), (0, 1), arr)


# --- pulling taut -----------------------------------------------------------------------


def test_taut_optimum_is_a_pure_lift() -> None:
    opt = taut_optimum(D, 150.0)
    assert opt is not None
    lift = math.sqrt(150.0**2 - (D - EW) ** 2)  # flat plates: α² = (D − E_W)² + Δz²
    assert opt.phi == 0.0
    assert opt.r == pytest.approx(10.0 + lift, abs=1e-6)
    assert opt.alpha == pytest.approx(150.0, abs=1e-9)
    assert opt.gamma == pytest.approx(math.atan2(lift, D - EW), abs=1e-9)
    # A material shorter than the flat gap can never be made taut by lifting: it already is.
    assert taut_optimum(D, 100.0) is None


def test_pulling_taut_curves() -> None:
    lengths = np.array([100.0, 150.0, 250.0])
    curves = pulling_taut(D, lengths, [50.0, 90.0])
    assert np.isnan(curves.phi[:, 0]).all()  # L < D − E_W: even flat is too tight
    # A long material leaves the workspace as the limit; a shorter one the material.
    assert curves.phi[1, 2] == pytest.approx(float(phi_radially_symmetric(90.0)), abs=1e-9)
    assert not curves.taut[1, 2]
    assert curves.taut[1, 1]
    assert np.all(curves.phi[:, 1] < curves.phi[:, 2])
    assert np.all(curves.gamma[:, 1] > 0)


# --- strain margin from the saturated canonical table -------------------------------------


def _saturated_row(transition: Transition, tile: TileGeometry) -> np.ndarray:
    # The table as the paper wrote it: φ is the polar angle, the 25° entries saturate.
    table = default_pose_table().with_phi_meaning("polar")
    poses = np.zeros((2, 2, 3))
    for role, rc in ROLE_TILES.items():
        s = saturate_pose(*table.polar_pose(transition, role, tile.plate_model), tile)
        assert s.ok
        poses[rc] = (float(s.delta), float(s.phi), float(s.r))
    return poses


def _worst_strain(arr: ArrayGeometry) -> float:
    worst = 0.0
    zero = arr.model_copy(update={"strain_margin": 0.0})
    for t in Transition:
        for v in check_material(_saturated_row(t, arr.tile), zero):
            worst = max(worst, v.strain)
    return worst


def _worst_strain_all_orientations(arr: ArrayGeometry) -> tuple[float, str, np.ndarray]:
    """Worst strain over EVERY transition of the generalised table on ``arr``.

    The tile reaches further along some δ than others (23.3° vs 15.7° at r = 90),
    so mirrored copies of one table row saturate differently: the k = 0 row alone
    does not bound the strain the controller will command.
    """
    part = RegionPartition(arr)
    pose_map = TransitionPoseMap(part, default_pose_table().with_phi_meaning("polar"))
    zero = arr.model_copy(update={"strain_margin": 0.0})
    worst, where, worst_poses = 0.0, "", np.zeros((arr.rows, arr.cols, 3))
    for region in part.regions():
        for nxt in part.neighbours(region.id):
            p = pose_map.poses(region.id, nxt).as_array()
            s = saturate_pose(p[..., 0], p[..., 1], p[..., 2], arr.tile)
            assert np.all(s.ok)
            sat = np.stack([s.delta, s.phi, s.r], axis=-1)
            for v in check_material(sat, zero):
                if v.strain > worst:
                    worst, where = v.strain, f"{region.id}->{nxt} {v.tile_a}-{v.tile_b} {v.kind}"
                    worst_poses = sat
    return worst, where, worst_poses


def test_saturated_table_passes_with_default_margin() -> None:
    arr = ArrayGeometry()
    assert arr.strain_margin == 0.45
    for t in Transition:
        assert check_material(_saturated_row(t, arr.tile), arr) == [], t
    # In its k = 0 orientation the worst pair (centre_to_inter_tile, NW–SW) stretches 28.8 %.
    assert _worst_strain(arr) == pytest.approx(0.2883, abs=5e-4)


def test_default_margin_covers_every_orientation_of_the_table() -> None:
    # Mirrored INTER_TILE -> TILE toward an east tile: the assisting tile tilts along
    # δ = π where it reaches 23°, and the strip stretches to α = 216.2 mm (+44.1 %).
    for rows, cols in ((2, 2), (3, 3)):
        arr = ArrayGeometry(rows=rows, cols=cols)
        worst, where, poses = _worst_strain_all_orientations(arr)
        assert worst == pytest.approx(0.4415, abs=5e-4), where
        assert check_material(poses, arr) == [], where
        # 1 % below the worst strain the same pose set is refused.
        assert check_material(poses, arr.model_copy(update={"strain_margin": 0.43})) != []


def test_saturated_table_fails_without_margin() -> None:
    arr = ArrayGeometry(strain_margin=0.0)
    row = check_material(_saturated_row(Transition.CENTRE_TO_INTER_TILE, arr.tile), arr)
    worst = max(row, key=lambda v: v.strain)
    assert {worst.tile_a, worst.tile_b} in ({(0, 0), (1, 0)}, {(0, 1), (1, 1)})
    assert worst.value == pytest.approx(193.25, abs=0.01)
    assert check_material(_saturated_row(Transition.INTER_TILE_TO_TILE, arr.tile), arr) != []
