"""The inverse bilinear map (sim.physics.bilinear) and the sheet kernel's compiled copy of it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from sim.physics import sheet_kernels
from sim.physics.bilinear import (
    EDGE_TOL,
    bilinear,
    inverse_bilinear,
    inverse_bilinear_cell,
    inverse_bilinear_point,
)

#: A non-convex quad (q00, q10, q01, q11) where the root of t nearer 0.5 is the
#: fold's, outside the patch (s ≈ 3.3), while (0.872, 0.046) is inside: the
#: defect where no deformed sheet cell held a ball.
NON_CONVEX = np.array(
    [
        [-0.09050289811084351, 0.3109817631707558],
        [0.9494770381739241, -0.3897779610392336],
        [0.3796629277788483, 1.1431535733741796],
        [0.24509808549893475, 0.9060429683410367],
    ]
)


def _quads(n: int, spread: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` unit squares with corners moved by N(0, ``spread``) (many non-convex),
    and a point inside each, (n, 4, 2) and (n, 2) (s, t)."""
    rng = np.random.default_rng(seed)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    quads = square + rng.normal(0.0, spread, (n, 4, 2))
    return quads, rng.uniform(0.01, 0.99, (n, 2))


#: One cell's solver: 8 corner coordinates and the point's 2 → (inside, s, t).
CellSolver = Callable[..., tuple[bool, float, float]]


def _scalar_solvers() -> list[CellSolver]:
    solvers: list[CellSolver] = [inverse_bilinear_cell]
    if sheet_kernels.AVAILABLE:
        solvers.append(sheet_kernels._inverse_bilinear)  # the numba-compiled one
    return solvers


def _assert_recovers(quads: np.ndarray, p: np.ndarray, s: np.ndarray, t: np.ndarray) -> None:
    lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
    assert np.all((s >= lo) & (s <= hi) & (t >= lo) & (t <= hi))
    back = bilinear(quads, np.clip(s, 0, 1), np.clip(t, 0, 1))
    np.testing.assert_allclose(back, p, atol=1e-7)


def test_non_convex_quad_point_is_found_by_every_path() -> None:
    st_true = np.array([0.87224057, 0.04639005])
    p = bilinear(NON_CONVEX, st_true[:1], st_true[1:])[0]
    s, t = inverse_bilinear(NON_CONVEX, p)
    _assert_recovers(NON_CONVEX, p, s, t)
    q12 = np.c_[NON_CONVEX, np.zeros(4)].ravel().tolist()
    found = inverse_bilinear_point(q12, float(p[0]), float(p[1]))
    assert found is not None
    np.testing.assert_allclose(found, (s, t), atol=1e-12)
    for solve in _scalar_solvers():
        inside, s1, t1 = solve(*NON_CONVEX.ravel(), *p)
        assert inside
        np.testing.assert_allclose((s1, t1), (s, t), atol=1e-12)


@pytest.mark.parametrize("spread", [0.1, 0.3, 0.6])
def test_every_point_of_a_deformed_quad_is_found(spread: float) -> None:
    quads, st_true = _quads(20_000, spread)
    p = bilinear(quads, st_true[:, 0], st_true[:, 1])
    s, t = inverse_bilinear(quads, p)
    _assert_recovers(quads, p, s, t)
    for solve in _scalar_solvers():
        got = np.array(
            [solve(*q.ravel(), *pt) for q, pt in zip(quads[:2000], p[:2000], strict=True)]
        )
        assert got[:, 0].all()
        np.testing.assert_allclose(got[:, 1], np.clip(s[:2000], 0, 1), atol=1e-9)
        np.testing.assert_allclose(got[:, 2], np.clip(t[:2000], 0, 1), atol=1e-9)


def test_points_outside_a_convex_quad_are_not_found() -> None:
    quads, st_true = _quads(5000, 0.1, seed=1)
    s_out = np.where(st_true[:, 0] > 0.5, 1.02, -0.02)  # just past the s = 0 or 1 edge
    p = bilinear(quads, s_out, st_true[:, 1])
    s, t = inverse_bilinear(quads, p)
    lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
    assert not np.any((s >= lo) & (s <= hi) & (t >= lo) & (t <= hi))
    for solve in _scalar_solvers():
        assert not any(
            solve(*q.ravel(), *pt)[0] for q, pt in zip(quads[:500], p[:500], strict=True)
        )
