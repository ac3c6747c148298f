"""The 2.5D surface: plates, strips (catenaries of length L) and centre patches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.physics.catenary import catenary_offset, solve_catenary
from sim.physics.surface import PieceKind, SurfaceGeometry
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import effector_centre, plate_rotation

ARRAY = ArrayGeometry()  # 2×2, D = 261, L = 150, E_W = 150, E_H = 10


def _level(array: ArrayGeometry, r: float = 90.0) -> np.ndarray:
    poses = np.zeros((array.rows, array.cols, 3))
    poses[..., 2] = r
    return poses


def _symmetric_catenary_sag(span: float, length: float) -> float:
    """Sag of a level catenary y = a·cosh(x/a), by bisection on 2a·sinh(span/2a) = length."""
    lo, hi = 1e-3, 1e6
    for _ in range(200):
        a = 0.5 * (lo + hi)
        if 2 * a * math.sinh(span / (2 * a)) > length:
            lo = a
        else:
            hi = a
    return a * (math.cosh(span / (2 * a)) - 1)


def test_level_strip_sag_matches_independent_catenary() -> None:
    geom = SurfaceGeometry(ARRAY, _level(ARRAY))
    gap = ARRAY.spacing - ARRAY.tile.effector_width  # 111 mm
    expected = _symmetric_catenary_sag(gap, ARRAY.material_length)
    # Mid-point of the strip between the two northern tiles (x = 0) and of the
    # one between the two western tiles (y = 0).
    z = geom.heights(np.array([0.0, -130.5]), np.array([130.5, 0.0]))
    plate_top = 90.0 + ARRAY.tile.effector_height
    np.testing.assert_allclose(plate_top - z, expected, atol=0.01)
    # Our notes quote 46 mm (their 2.5D) and 47 mm (MuJoCo with bending).
    assert 43.0 < expected < 48.0


def test_level_centre_sags_as_the_diagonal_catenary() -> None:
    geom = SurfaceGeometry(ARRAY, _level(ARRAY))
    gap = ARRAY.spacing - ARRAY.tile.effector_width
    diagonal = _symmetric_catenary_sag(math.sqrt(2) * gap, math.sqrt(2) * ARRAY.material_length)
    z = float(geom.heights(0.0, 0.0))
    assert 100.0 - z == pytest.approx(diagonal, abs=0.05)
    # Strictly shallower than the two strip sags summed (the over-count).
    strip = _symmetric_catenary_sag(gap, ARRAY.material_length)
    assert 100.0 - z < 2 * strip - 20.0


def test_strip_straight_when_tiles_tilt_apart() -> None:
    array = ArrayGeometry(rows=1, cols=2)
    poses = np.array([[[math.pi, 0.2, 90.0], [0.0, 0.2, 90.0]]])
    geom = SurfaceGeometry(array, poses)
    w_ne, w_se = geom.corners[0, 0, 0], geom.corners[0, 0, 3]
    e_nw, e_sw = geom.corners[0, 1, 1], geom.corners[0, 1, 2]
    assert np.linalg.norm(e_nw - w_ne) >= array.material_length  # the gap reached L
    strip_id = np.array([0])
    assert geom.strip_taut(strip_id).all()
    # Along the middle of the strip the surface is the straight chord.
    xs = np.linspace(w_ne[0] + 1, e_nw[0] - 1, 50)
    z = geom.heights(xs, np.zeros_like(xs))
    a = 0.5 * (w_ne + w_se)
    b = 0.5 * (e_nw + e_sw)
    chord = a[2] + (xs - a[0]) / (b[0] - a[0]) * (b[2] - a[2])
    np.testing.assert_allclose(z, chord, atol=1e-6)
    # Same tiles level: it sags.
    level = SurfaceGeometry(array, _level(array))
    assert not level.strip_taut(strip_id).any()
    assert float(level.heights(0.0, 0.0)) < 100.0 - 40.0


def test_centre_taut_lies_on_bilinear_corners() -> None:
    """All four tiles tilted away from the centre: the centre square goes flat."""
    poses = np.array(
        [
            [[3 * math.pi / 4, 0.22, 90.0], [math.pi / 4, 0.22, 90.0]],
            [[5 * math.pi / 4, 0.22, 90.0], [7 * math.pi / 4, 0.22, 90.0]],
        ]
    )
    geom = SurfaceGeometry(ARRAY, poses)
    taut = geom.strip_taut(np.arange(4))  # strips N (EW row 0), S (EW row 1), W, E
    # The strip ends at the centre square are straight (the outer ends may not be).
    assert taut[0, 0]
    assert taut[1, -1]
    assert taut[2, -1]
    assert taut[3, 0]
    assert not taut.all()
    c = geom.corners
    inner = np.array([c[1, 0, 0], c[1, 1, 1], c[0, 0, 3], c[0, 1, 2]])  # d.NE, e.NW, a.SE, b.SW
    z0 = float(geom.heights(0.0, 0.0))
    assert z0 == pytest.approx(float(inner[:, 2].mean()), abs=1e-6)  # symmetric: mean of corners
    # Far higher than the level centre sag (the sphere-lifting effect).
    assert z0 - float(SurfaceGeometry(ARRAY, _level(ARRAY)).heights(0.0, 0.0)) > 60.0


@pytest.mark.parametrize("model", ["mirror", "paper"])
def test_plate_height_is_the_top_plane(model: str) -> None:
    array = ArrayGeometry(tile=TileGeometry(plate_model=model))
    delta, phi, r = 0.7, 0.15, 80.0
    poses = _level(array)
    poses[1, 0] = (delta, phi, r)  # south-west tile
    geom = SurfaceGeometry(array, poses)
    rot = plate_rotation(delta, phi, array.tile.plate_model)
    normal = rot[:, 2]
    cx, cy = array.tile_centre(1, 0)
    top = effector_centre(delta, phi, r) + array.tile.effector_height * normal
    top[:2] += (cx, cy)
    rng = np.random.default_rng(1)
    xy = top[:2] + rng.uniform(-40, 40, size=(50, 2))
    z = geom.heights(xy[:, 0], xy[:, 1])
    expected = top[2] - ((xy - top[:2]) @ normal[:2]) / normal[2]
    np.testing.assert_allclose(z, expected, atol=1e-9)
    where = geom.locate(xy[:, 0], xy[:, 1])
    assert (geom.layout.kind[where.piece] == PieceKind.PLATE).all()
    assert (where.piece == 2).all()  # row 1, col 0 of a 2×2


def test_off_the_outline_is_nan() -> None:
    geom = SurfaceGeometry(ARRAY, _level(ARRAY))
    edge = 130.5 + 75.0
    z = geom.heights(
        np.array([edge + 1, 0.0, -edge - 1, edge - 1]), np.array([0.0, edge + 1, 0, 0])
    )
    assert np.isnan(z[:3]).all()
    assert np.isfinite(z[3])


@given(
    st.lists(
        st.tuples(st.floats(0, 2 * math.pi), st.floats(0.0, 0.22), st.floats(50.0, 115.0)),
        min_size=4,
        max_size=4,
    ),
    # Lines inside the outline (±205.5 mm less what tilted edge plates pull in).
    st.floats(-170.0, 170.0),
)
def test_surface_is_continuous(poses_list: list[tuple[float, float, float]], offset: float) -> None:
    """Dense lines across the array never jump: the pieces share their boundaries."""
    poses = np.array(poses_list).reshape(2, 2, 3)
    geom = SurfaceGeometry(ARRAY, poses)
    step = 0.25
    line = np.arange(-180.0, 180.0, step)
    for xs, ys in ((line, np.full_like(line, offset)), (np.full_like(line, offset), line)):
        z = geom.heights(xs, ys)
        ok = np.isfinite(z)
        assert ok.mean() > 0.9  # the line crosses the array (tilted edge plates pull in)
        dz = np.abs(np.diff(z))[ok[1:] & ok[:-1]]
        # Steepest material is well under 80° here; a piece mix-up jumps tens of mm.
        assert dz.max() < 6.0 * step


@given(st.floats(20.0, 149.0), st.floats(-60.0, 60.0))
def test_catenary_has_arc_length_l(span: float, rise: float) -> None:
    length = 150.0
    params = solve_catenary(span, rise, length)
    t = np.linspace(0.0, 1.0, 20001)
    z = catenary_offset(params, t)
    arc = float(np.sum(np.hypot(np.diff(t * span), np.diff(z))))
    assert z[0] == pytest.approx(0.0, abs=1e-9)
    assert z[-1] == pytest.approx(rise, abs=1e-6)
    if math.hypot(span, rise) < length:
        assert arc == pytest.approx(length, rel=1e-4)
        assert (z < rise * t - 1e-6).any()  # hangs below the chord
        assert (z <= rise * t + 1e-9).all()  # and never above it
    else:
        assert bool(params.taut)


_POSE = st.tuples(st.floats(0, 2 * math.pi), st.floats(0.0, 0.22), st.floats(50.0, 115.0))


@given(
    st.lists(_POSE, min_size=12, max_size=12),
    st.lists(
        st.tuples(st.floats(-420.0, 420.0), st.floats(-300.0, 300.0)), min_size=20, max_size=20
    ),
)
def test_point_path_equals_vector_path_on_3x4(
    poses_list: list[tuple[float, float, float]], points: list[tuple[float, float]]
) -> None:
    """The object's plain-float path and the vectorised path are one model."""
    array = ArrayGeometry(rows=3, cols=4)
    poses = np.array(poses_list).reshape(3, 4, 3)
    xy = np.array(points)
    vector = SurfaceGeometry(array, poses).heights(xy[:, 0], xy[:, 1])
    scalar_geom = SurfaceGeometry(array, poses)
    scalar = np.array([scalar_geom.height_point(float(x), float(y))[0] for x, y in xy])
    np.testing.assert_allclose(scalar, vector, rtol=0, atol=1e-9, equal_nan=True)


@given(st.lists(_POSE, min_size=4, max_size=4), st.lists(_POSE, min_size=4, max_size=4))
def test_reusing_the_previous_surface_changes_nothing(
    before: list[tuple[float, float, float]], after: list[tuple[float, float, float]]
) -> None:
    """Warm-started catenaries and kept corners give the cold-built surface."""
    p0 = np.array(before).reshape(2, 2, 3)
    p1 = np.array(after).reshape(2, 2, 3)
    p1[0, 0] = p0[0, 0]  # one tile holds, three move
    xs, ys = np.meshgrid(np.linspace(-200, 200, 41), np.linspace(-200, 200, 41))
    old = SurfaceGeometry(ARRAY, p0)
    old.heights(xs, ys)  # prepare everything, as a running simulation would
    warm = SurfaceGeometry(ARRAY, p1, previous=old).heights(xs, ys)
    cold = SurfaceGeometry(ARRAY, p1).heights(xs, ys)
    np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-9, equal_nan=True)


def test_corners_agree_with_the_shared_frames_module() -> None:
    """Our lazy per-tile corners are tilenet.frames.plate_corners_array's (mirror
    model, including a tile mounted a quarter turn round)."""
    from tilenet.frames import plate_corners_array

    array = ArrayGeometry(rows=2, cols=3).with_yaws({(0, 1): 1, (1, 2): 3})
    rng = np.random.default_rng(5)
    poses = np.stack(
        [
            rng.uniform(0, 2 * math.pi, (2, 3)),
            rng.uniform(0, 0.2, (2, 3)),
            rng.uniform(60, 110, (2, 3)),
        ],
        axis=-1,
    )
    np.testing.assert_allclose(
        SurfaceGeometry(array, poses).corners, plate_corners_array(poses, array), atol=1e-9
    )
