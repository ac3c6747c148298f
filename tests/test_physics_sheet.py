"""The deformable sheet: its parameters, statics against the analytic strip, objects on it.

The long runs need the compiled kernel (the ``[fast]`` extra, numba) and skip
without it; the numpy path is held equal to it on a short run.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.physics import PieceKind, PlacementError, object_spec
from sim.physics import validation as v
from sim.physics.backends import make_physics
from sim.physics.deformable import DeformableSurface
from sim.physics.sheet_kernels import AVAILABLE
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from tilenet.geometry import ArrayGeometry

needs_kernel = pytest.mark.skipif(not AVAILABLE, reason="needs numba (the [fast] extra)")
STRIP = ArrayGeometry(rows=1, cols=2)
SHORT = SheetNumerics(settle=0.05)


def test_derived_material_figures() -> None:
    m = SheetMaterial()
    assert m.membrane_stiffness(False) == pytest.approx(2e6 * 1.5e-3)
    assert m.membrane_stiffness(True) == pytest.approx(3000.0 + 3e9 * 1e-4)
    rubber_d = 2e6 * 1.5e-3**3 / (12 * (1 - 0.45**2))
    assert m.bending_stiffness(False) == pytest.approx(rubber_d)
    # The stiff film moves the neutral axis to itself: D grows ~4.8×, not 100×.
    assert 3.0 < m.bending_stiffness(True) / rubber_d < 6.0
    assert m.areal_density(False) == pytest.approx(930 * 1.5e-3)
    with pytest.raises(ValueError, match="loss factors"):
        SheetMaterial(rubber_loss=1.5)
    with pytest.raises(ValueError, match="cell"):
        SheetNumerics(cell=0.0)


def test_grid_bonds_plates_and_labels_regions() -> None:
    sim = DeformableSurface(ArrayGeometry(), numerics=SHORT)
    g = sim.grid
    kinds = set(np.unique(g.cell_kind))
    assert kinds == {PieceKind.PLATE, PieceKind.STRIP, PieceKind.CENTRE}
    assert np.array_equal(g.cell_pvc, g.cell_kind != PieceKind.CENTRE)
    # Bonded nodes sit on their plates: level plates at the neutral pose, 100 mm.
    bonded = sim.state.x[~g.free]
    np.testing.assert_allclose(bonded[:, 2], 100.0, atol=1e-9)
    # Mass: the sheet's area (4 plates, 4 strips, 1 centre of 150 mm squares)
    # times the areal densities.
    m = SheetMaterial()
    area = 0.15 * 0.15
    expected = area * (8 * m.areal_density(True) + m.areal_density(False))
    assert g.mass.sum() == pytest.approx(expected, rel=1e-9)
    mesh = sim.sheet_mesh()
    assert len(mesh.faces) == 2 * (g.nu - 1) * (g.nv - 1)
    np.testing.assert_array_equal(mesh.vertices, sim.state.x)


@needs_kernel
def test_membrane_strip_matches_the_catenary() -> None:
    """Bending off, the sheet is the inextensible membrane of the analytic
    solution: within 0.6 mm under its own weight and under a line load."""
    membrane = SheetNumerics(bending_scale=0.0)
    assert v.strip_sag("sheet", numerics=membrane) == pytest.approx(v.catenary_reference(), abs=0.6)
    assert v.strip_sag("sheet", 3.0, numerics=membrane) == pytest.approx(
        v.catenary_reference(3.0), abs=0.6
    )
    assert v.strip_sag("25d") == pytest.approx(v.catenary_reference(), abs=1e-6)


@needs_kernel
def test_bending_changes_the_sag_by_millimetres() -> None:
    """The film's real bending stiffness moves the strip by a few mm, and makes
    it carry a line load with less extra sag than the membrane."""
    membrane, real = (
        v.strip_sag("sheet", numerics=SheetNumerics(bending_scale=0.0)),
        v.strip_sag("sheet"),
    )
    assert 0.3 < abs(real - membrane) < 3.0
    loaded = v.strip_sag("sheet", 3.0)
    assert 0.0 < loaded - real < v.catenary_reference(3.0) - v.catenary_reference()


@needs_kernel
def test_sphere_rolls_at_five_sevenths_g_sin_theta_on_a_plate() -> None:
    measured, expected = v.rolling_acceleration("sheet", tilt=0.2)
    assert measured == pytest.approx(expected, rel=0.01)


@needs_kernel
def test_an_object_dimples_the_sheet() -> None:
    sim = DeformableSurface(STRIP)
    before = float(sim.height_at(0.0, 0.0))
    sim.place_object("puck", 0.0, 0.0)
    for _ in range(300):
        sim.step(1e-3)
    state = sim.object_state()
    assert state.in_contact
    after = float(sim.height_at(*state.position[:2]))
    assert after < before - 0.3  # the puck's 67 g pushes the strip down
    # Taken off, the sheet springs back.
    sim.remove_object()
    sim.relax(0.5)
    assert float(sim.height_at(0.0, 0.0)) == pytest.approx(before, abs=0.2)


@needs_kernel
def test_every_point_of_the_dimpled_centre_square_lies_on_a_cell() -> None:
    # A sphere set down at (−50, 0) in the centre square pulls the cells beside
    # it out of convex shape in plan (at about 0.15 s); the locator once took
    # the inverse bilinear map's fold root there and found no cell at all
    # under up to 272 of a cell's 625 sample points (the ball "off the sheet").
    sim = DeformableSurface(ArrayGeometry())
    sim.place_object("sphere", -50.0, 0.0)
    where, g = sim._where, sim.grid
    cells = np.arange((g.nv - 1) * (g.nu - 1))
    s, t = (
        a.ravel() for a in np.meshgrid(np.linspace(0.02, 0.98, 25), np.linspace(0.02, 0.98, 25))
    )
    checked = 0
    for k in range(80):
        sim.step(2e-3)
        if k < 68:
            continue
        quads = where.cell_quads(cells)  # q00, q10, q01, q11
        ring = quads[:, [0, 1, 3, 2]]
        edge = np.roll(ring, -1, axis=1) - ring
        turn = (
            edge[..., 0] * np.roll(edge, -1, axis=1)[..., 1]
            - edge[..., 1] * np.roll(edge, -1, axis=1)[..., 0]
        )
        for cell in np.flatnonzero((turn > 0).any(axis=1) & (turn < 0).any(axis=1)):
            corners = np.broadcast_to(quads[cell], (len(s), 4, 2))
            p = (1 - t)[:, None] * ((1 - s)[:, None] * corners[:, 0] + s[:, None] * corners[:, 1])
            p += t[:, None] * ((1 - s)[:, None] * corners[:, 2] + s[:, None] * corners[:, 3])
            found, _, _ = where.locate_all(p)
            assert np.all(found >= 0), (k, int(cell), int(np.sum(found < 0)))
            checked += 1
    assert checked >= 5  # the scenario still makes non-convex cells


@needs_kernel
def test_loss_factor_brings_a_dropped_ball_to_rest_sooner() -> None:
    def last_motion(loss: float) -> float:
        r = v.drop_decay(loss, height=10.0, duration=0.8)
        speed = np.abs(np.gradient(r["z"], r["time"]))
        return float(r["time"][np.flatnonzero(speed > 1.0)[-1]])

    high, low = last_motion(0.1), last_motion(0.02)
    assert high < 0.6
    assert high < low


@needs_kernel
def test_the_floor_holds_the_sheet() -> None:
    """A floor 30 mm below the plates, above the 45 mm sag: the strip lands on
    it and never passes it (its 39 mm of slack then buckles up in between)."""
    sim = DeformableSurface(STRIP, numerics=SheetNumerics(floor=70.0))
    z = sim.state.x[:, 2]
    assert z.min() >= 70.0 - 1e-9
    assert np.count_nonzero(z < 70.0 + 1e-6) >= sim.grid.nv  # a line of it lies on the floor


@needs_kernel
def test_compiled_and_numpy_paths_agree() -> None:
    def run(compiled: bool) -> np.ndarray:
        sim = DeformableSurface(STRIP, numerics=SHORT, compiled=compiled)
        sim.place_object("sphere", 10.0, 5.0)
        for k in range(30):
            if k == 10:
                poses = np.zeros((1, 2, 3))
                poses[..., 2] = 92.0
                sim.set_plate_poses(poses)
            sim.step(1e-3)
        return np.concatenate([sim.state.x.ravel(), sim.object_state().position])

    np.testing.assert_allclose(run(True), run(False), rtol=0, atol=1e-6)


def test_numpy_path_runs_an_object() -> None:
    sim = DeformableSurface(STRIP, numerics=SHORT, compiled=False)
    sim.place_object("cube", -130.5, 0.0)
    for _ in range(5):
        sim.step(1e-3)
    state = sim.object_state()
    assert state.in_contact
    assert state.position[2] == pytest.approx(100.0 + 20.0, abs=0.05)  # on the plate


@needs_kernel
def test_several_objects_on_the_sheet_touch_and_are_deterministic() -> None:
    def run(seed: int) -> tuple[np.ndarray, int]:
        sim = make_physics("sheet", ArrayGeometry(), seed=seed, jitter=2.0)
        slick = replace(object_spec("puck"), mu_static=0.0, mu_kinetic=0.0)
        sim.place_object("puck", -130.5 + 20.0, 130.5, spec=slick, object_id=1)
        sim.place_object(
            "puck", -130.5 - 55.0, 130.5, spec=slick, object_id=2, velocity=(120.0, 0, 0)
        )
        out = []
        for _ in range(250):
            sim.step(1e-3)
            out.append(np.concatenate([s.position for s in sim.objects().values()]))
        return np.array(out), sim.contacts.count

    a, contacts = run(4)
    b, _ = run(4)
    assert np.array_equal(a, b)
    assert contacts >= 1
    gap = np.linalg.norm(a[:, :2] - a[:, 3:5], axis=1)
    assert gap.min() > 70.0 - 0.2


def test_placement_off_the_sheet_is_refused() -> None:
    sim = DeformableSurface(STRIP, numerics=SHORT, compiled=AVAILABLE)
    with pytest.raises(PlacementError):
        sim.place_object("cube", 400.0, 0.0)
    assert math.isnan(float(sim.height_at(400.0, 0.0)))
