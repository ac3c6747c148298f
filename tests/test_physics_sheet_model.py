"""The deformable sheet's model: bending of curvature only, compression capped at
buckling, a tension-field centre, the plates' load, the loss tangent, the
rolling ball's coupling and the compiled object path.

The runs need the compiled kernel (the ``[fast]`` extra, numba) and skip without it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.physics import sheet_bodies
from sim.physics import validation as v
from sim.physics.deformable import DeformableSurface
from sim.physics.objects import object_spec
from sim.physics.sheet_grid import SheetGrid
from sim.physics.sheet_kernels import AVAILABLE
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from tilenet.geometry import ArrayGeometry

needs_kernel = pytest.mark.skipif(not AVAILABLE, reason="needs numba (the [fast] extra)")
STRIP = ArrayGeometry(rows=1, cols=2)
ARRAY = ArrayGeometry()


def test_in_plane_strain_is_not_bending() -> None:
    """A flat sheet squeezed unevenly in its own plane feels no bending force;
    the same sheet bent out of its plane does."""
    grid = SheetGrid(STRIP, SheetMaterial(), SheetNumerics())
    u, vv = np.meshgrid(grid.u, grid.v)
    rng = np.random.default_rng(3)
    flat = np.stack([u + rng.normal(0, 2.0, u.shape), vv + rng.normal(0, 2.0, u.shape), 0 * u], -1)
    still = np.zeros_like(flat)
    assert np.abs(grid.bending_forces(flat, still)).max() < 1e-9
    bent = flat.copy()
    bent[..., 2] = 20.0 * np.sin(math.pi * u / u.max())
    assert np.abs(grid.bending_forces(bent, still)).max() > 1.0


def test_springs_buckle_at_the_euler_load_of_their_strip() -> None:
    m, num = SheetMaterial(), SheetNumerics()
    grid = SheetGrid(STRIP, m, num)
    d_film = m.bending_stiffness(True) * 1e6  # kg·mm²/s²
    for spr in grid.springs:
        # Every spring here lies in film-covered cells (plates and strip).
        shares = np.round(spr.stiffness / (0.375 * m.membrane_stiffness(True)))
        np.testing.assert_allclose(
            spr.buckling, shares * 0.375 * math.pi**2 * d_film / spr.rest, rtol=1e-9
        )
    # The bare rubber of a 2×2's centre is a tension-field membrane: no compression.
    centre = SheetGrid(ARRAY, m, num)
    film = np.isin(centre.cell_kind, [k for k in m.pvc_on])
    assert not film.all()
    assert min(float(s.buckling.min()) for s in centre.springs) == 0.0
    linear = SheetGrid(ARRAY, m, replace(num, buckling=False))
    assert all(np.isinf(s.buckling).all() for s in linear.springs)


@needs_kernel
def test_the_centre_square_hangs_as_a_symmetric_bowl() -> None:
    """Level 2×2: the slack centre hangs deeper than the strips (where a ball
    comes to rest), and the four strips sag alike."""
    sim = DeformableSurface(ARRAY)
    strips = [sim.height_at(x, y) for x, y in ((0, 130.5), (130.5, 0), (0, -130.5), (-130.5, 0))]
    centre = float(sim.height_at(0.0, 0.0))
    assert np.ptp(strips) < 1.0
    assert float(np.mean(strips)) - centre > 10.0
    sim.place_object("sphere", 20.0, -15.0)
    for _ in range(2000):
        sim.step(1e-3)
    st = sim.object_state()
    assert st.on_array
    assert st.in_contact
    assert math.hypot(*st.position[:2]) < 15.0  # rolled into the bowl and stayed


@needs_kernel
@pytest.mark.parametrize("array", [STRIP, ARRAY], ids=["1x2", "2x2"])
def test_the_plates_carry_the_sheets_weight(array: ArrayGeometry) -> None:
    sim = DeformableSurface(array)
    g = sim.grid
    total = np.zeros(3)
    per_tile = np.zeros((array.rows * array.cols, 3))
    steps = 200
    for _ in range(steps):
        sim.step(1e-3)
        r = sim.state.reaction
        total += r[~g.free].sum(0)
        for t in range(len(per_tile)):
            per_tile[t] += r[g.tile.ravel() == t].sum(0)
    total /= steps
    per_tile /= steps
    weight = float(g.mass.sum()) * sim.state.gravity  # kg·mm/s² (mN)
    assert total[2] == pytest.approx(-weight, rel=1e-3)
    assert np.abs(total[:2]).max() < 1e-3 * weight
    # By symmetry every tile carries the same share.
    np.testing.assert_allclose(per_tile[:, 2], -weight / len(per_tile), rtol=5e-3)


@needs_kernel
def test_the_strip_loads_each_plate_on_its_inner_side() -> None:
    """On a 2×2 each tile carries the material on its two inner sides only: the
    moment about its plate centre tips the corner nearest the array centre down."""
    sim = DeformableSurface(ARRAY)
    loads = np.zeros((2, 2, 6))
    for _ in range(100):
        sim.step(1e-3)
        loads += sim.plate_loads() / 100
    for row in range(2):
        for col in range(2):
            f, m = loads[row, col, :3], loads[row, col, 3:]
            x, y = ARRAY.tile_centre(row, col)
            # Where the load acts, from the plate centre: toward the array centre.
            lever = np.cross(f, m) / float(f @ f)
            assert lever[0] * x < 0
            assert lever[1] * y < 0
            assert -f[2] > 0.5  # N: its film, half of two strips, a quarter of the centre


@needs_kernel
def test_the_loss_tangent_grows_with_frequency_as_kelvin_voigt() -> None:
    """The virtual DMA of a taut rubber strip: what the material adds to the
    loss tangent is η·f/f_ref (Kelvin–Voigt) within 15 % at 5 and 10 Hz; the
    XPBD projection adds a numerical loss of its own, ~⅓ of η = 0.05 at 10 Hz."""
    for f in (5.0, 10.0):
        with_loss, without = v.loss_tangent(f), v.loss_tangent(f, loss=0.0)
        material = with_loss["loss_tangent"] - without["loss_tangent"]
        assert material == pytest.approx(with_loss["expected"], rel=0.15)
        assert 0.0 < without["loss_tangent"] < 0.4 * with_loss["expected"] + 1e-3
    # The taut strip's stiffness is the lattice's (set by m/h²), below E·t·w/L.
    assert 0 < with_loss["static"] < SheetMaterial().membrane_stiffness(False)


@needs_kernel
def test_a_ball_dropped_on_a_lightly_damped_strip_comes_to_rest() -> None:
    """η = 0.02 (the film's): the ball lands, settles and stays (the coupling
    does not feed the sheet's motion back into it)."""
    r = v.drop_decay(0.02, height=10.0, duration=1.2)
    z = r["z"]
    late = z[r["time"] > 0.7]
    assert np.ptp(late) < 0.1
    assert abs(float(late.mean()) - float(z[r["time"] > 0.4][0])) < 0.5


@needs_kernel
def test_compiled_object_path_matches_the_python_one(monkeypatch: pytest.MonkeyPatch) -> None:
    def run(compiled_bodies: bool, kind: str, xy: tuple[float, float], height: float) -> np.ndarray:
        monkeypatch.setattr(sheet_bodies, "AVAILABLE", compiled_bodies)
        sim = DeformableSurface(ARRAY, numerics=SheetNumerics(settle=0.1))
        sim.place_object(kind, *xy, height=height)
        out = []
        for k in range(300):
            if k % 10 == 0:
                t = k * 1e-3
                poses = np.zeros((2, 2, 3))
                poses[..., 2] = 90.0
                poses[0, 0] = (0.0, 0.1 * min(4 * t, 1.0), 90.0)
                poses[1, 1] = (math.pi / 2, 0.05, 90.0 - 10.0 * min(4 * t, 1.0))
                sim.set_plate_poses(poses)
            sim.step(1e-3)
            st = sim.object_state()
            out.append(np.concatenate([st.position, st.velocity, [st.in_contact, st.sticking]]))
        return np.concatenate([np.ravel(out), sim.state.x.ravel()])

    for kind, xy, height in [
        ("puck", (-110.0, 130.0), 0.0),
        ("sphere", (0.0, 10.0), 5.0),
        ("cube", (-60.0, 120.0), 0.0),
        ("tetrahedron", (0.0, 130.0), 0.0),
    ]:
        fast, slow = run(True, kind, xy, height), run(False, kind, xy, height)
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-6, err_msg=kind)


def test_a_rolling_spec_on_the_sheet_keeps_its_own_friction() -> None:
    """Placement keeps the object's own spec on the film and the rubber μ elsewhere."""
    sim = DeformableSurface(ARRAY, numerics=SheetNumerics(settle=0.01), compiled=False)
    ball = replace(object_spec("sphere"), mu_static=0.5, mu_kinetic=0.4)
    sim.place_object("sphere", -130.5, 130.5, spec=ball)
    on_pvc, on_rubber = sim._specs[0]
    assert on_pvc == ball
    assert (on_rubber.mu_static, on_rubber.mu_kinetic) == (0.8, 0.7)
