"""Validation cases of the surface models, shared by ``tests/test_physics_sheet.py``
and ``bench/physics_sheet.py`` (which prints them as a table and writes JSON).

Each case builds a model, runs it and returns plain numbers (mm, s, ratios):

* :func:`strip_sag` — one strip between two level plates (a 1×2 array),
  under its own weight and optionally a line load across its middle, from a
  backend, at the strip's centre line; :func:`catenary_reference` the
  analytic inextensible solution for the same strip;
* :func:`array_heights` — sag below the plate tops at named points of a
  level 2×2 (strip middle, strip outer edge, strip inner end, centre);
* :func:`rolling_acceleration` — a free sphere on a plate tilted θ:
  its acceleration against 5/7·g·sin θ;
* :func:`drop_decay` — a sphere dropped onto the middle of a strip: the
  energy of the ball and sheet over time, for a loss factor;
* :func:`loss_tangent` — a dynamic mechanical analysis of a taut strip: one
  plate oscillates along the strip, the force the strip puts on it (read
  from the projection) is fitted to stiffness and damping, and the loss
  tangent compared with the Kelvin–Voigt material's η·f/f_ref.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from sim.physics.backends import make_physics
from sim.physics.base import SurfacePhysics
from sim.physics.deformable import DeformableSurface
from sim.physics.layout import PieceKind
from sim.physics.model25d import GRAVITY
from sim.physics.objects import object_spec
from sim.physics.references import catenary_sag
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from sim.physics.sheet_solver import advance, energies
from tilenet.geometry import ArrayGeometry

__all__ = [
    "POINTS_2X2",
    "array_heights",
    "catenary_reference",
    "drop_decay",
    "loss_tangent",
    "rolling_acceleration",
    "strip_sag",
]

STRIP = ArrayGeometry(rows=1, cols=2)
ARRAY_2X2 = ArrayGeometry()
#: Named plan points of the level 2×2 (mm): on the northern east–west strip,
#: and the centre square's middle.
POINTS_2X2 = {
    "strip middle": (0.0, 130.5),
    "strip outer edge": (0.0, 203.0),
    "strip inner end": (0.0, 58.0),
    "centre": (0.0, 0.0),
}
_TOP = 100.0  # plate top at the neutral pose, mm


def catenary_reference(line_load: float = 0.0, pvc: bool = True) -> float:
    """Mid-span sag (mm) of the inextensible strip: span D − E_W, length L,
    the sheet's weight (with or without the film), a ``line_load`` N/m across
    the strip at mid-span."""
    m = SheetMaterial()
    w = m.areal_density(pvc) * GRAVITY * 1e-3  # N/m²
    span = (STRIP.spacing - STRIP.tile.effector_width) * 1e-3
    return 1e3 * catenary_sag(span, STRIP.material_length * 1e-3, w, line_load)


def strip_sag(backend: str = "sheet", line_load: float = 0.0, **options: Any) -> float:
    """Sag (mm) below the plate tops at the middle of the 1×2 strip's centre
    line after 0.2 s; ``line_load`` N/m (sheet only) spread over the middle
    column of nodes; ``options`` to the backend."""
    sim = make_physics(backend, STRIP, **options)
    if line_load:
        if not isinstance(sim, DeformableSurface):
            raise ValueError("a line load needs the sheet backend")
        _line_load(sim, line_load)
        sim.relax(1.0)
    _run(sim, 0.2)
    return _TOP - float(sim.height_at(0.0, 0.0))


def _line_load(sim: DeformableSurface, line_load: float) -> None:
    g = sim.grid
    x = sim.state.x.reshape(g.nv, g.nu, 3)
    col = int(np.argmin(np.abs(x[g.nv // 2, :, 0])))
    ext = sim.state.external.reshape(g.nv, g.nu, 3)
    span = np.diff(g.v)
    share = np.zeros(g.nv)  # mm of the strip's width each node carries
    share[:-1] += span / 2
    share[1:] += span / 2
    # N/m × mm = mN = kg·mm/s² (the model's force unit).
    ext[:, col, 2] = -line_load * share


def _run(sim: SurfacePhysics, duration: float, dt: float = 1e-3) -> None:
    for _ in range(round(duration / dt)):
        sim.step(dt)


def array_heights(backend: str = "sheet", **options: Any) -> dict[str, float]:
    """Sag below the plate tops (mm) at :data:`POINTS_2X2` of a level 2×2 after 0.2 s."""
    sim = make_physics(backend, ARRAY_2X2, **options)
    _run(sim, 0.2)
    return {k: _TOP - float(sim.height_at(*p)) for k, p in POINTS_2X2.items()}


def rolling_acceleration(
    backend: str = "sheet", tilt: float = 0.2, duration: float = 0.15, **options: Any
) -> tuple[float, float]:
    """(measured, 5/7·g·sin θ) mm/s² for an ideal sphere (no rolling resistance)
    on tile (1, 0) of a 2×2 tilted ``tilt`` rad toward +x (the mirror model:
    φ = tilt/2)."""
    poses = np.zeros((2, 2, 3))
    poses[..., 2] = 90.0
    poses[1, 0] = (0.0, tilt / 2, 90.0)
    sim = make_physics(backend, ARRAY_2X2, poses=poses, **options)
    ideal = replace(object_spec("sphere"), rolling_resistance=0.0)
    sim.place_object("sphere", -130.5 - 40.0, -130.5, spec=ideal)
    _run(sim, duration)
    speed = float(np.linalg.norm(sim.object_state().velocity))
    return speed / duration, 5.0 / 7.0 * GRAVITY * math.sin(tilt)


def drop_decay(
    loss: float | None = None, height: float = 10.0, duration: float = 1.0, **options: Any
) -> dict[str, Any]:
    """A sphere dropped ``height`` mm onto the middle of the 1×2 strip: the
    total mechanical energy (J) of ball and sheet against time, relative to
    its value at the first touch, and the ball's height. ``loss`` sets both
    loss factors (None: the defaults)."""
    material = SheetMaterial()
    if loss is not None:
        material = replace(material, rubber_loss=loss, pvc_loss=loss)
    sim = DeformableSurface(STRIP, material=material, **options)
    ball = replace(object_spec("sphere"), rolling_resistance=0.0)
    sim.place_object("sphere", 0.0, 0.0, spec=ball, height=height)
    times, total, z = [], [], []
    for k in range(round(duration / 1e-3)):
        sim.step(1e-3)
        st = sim.object_state()
        e = energies(sim.state)
        m = ball.mass
        v = st.velocity * 1e-3
        ball_e = 0.5 * m * float(v @ v) + m * GRAVITY * 1e-3 * st.position[2] * 1e-3
        times.append((k + 1) * 1e-3)
        total.append(ball_e + sum(e.values()))
        z.append(float(st.position[2]))
    return {"time": np.array(times), "energy": np.array(total), "z": np.array(z)}


def loss_tangent(
    frequency: float,
    *,
    film: bool = False,
    prestrain: float = 0.05,
    amplitude: float = 0.3,
    periods: int = 6,
    loss: float | None = None,
) -> dict[str, float]:
    """Dynamic mechanical analysis of a taut strip (a 1×2 whose tiles stand
    ``prestrain`` × L farther apart than the strip's length): the east plate
    oscillates along x by ± ``amplitude`` mm at ``frequency`` Hz; the strip's
    force on it, F(t) = Σ of the reaction at its bonded nodes, is fitted by
    least squares to F₀ + k′·x + c·ẋ over the last ``periods`` − 1 periods.

    Returns ``stiffness`` k′ (N/m), ``damping`` c (N·s/m), the measured
    ``loss_tangent`` c·ω/k′, the material's ``expected`` η·f/f_ref
    (Kelvin–Voigt: the loss factor is η at the reference frequency, ∝ f) and
    the ``static`` stiffness (N/m) from a stretch held still. ``film``: the
    strip carries the PVC film (else bare rubber); ``loss`` sets its loss
    factor (None: the material's)."""
    pvc_on = {PieceKind.PLATE, PieceKind.STRIP} if film else {PieceKind.PLATE}
    material = SheetMaterial(pvc_on=frozenset(pvc_on))
    if loss is not None:
        material = replace(material, rubber_loss=loss, pvc_loss=loss)
    array = STRIP.model_copy(
        update={"spacing": STRIP.tile.effector_width + STRIP.material_length * (1 + prestrain)}
    )
    sim = DeformableSurface(array, material=material, numerics=SheetNumerics(settle=0.3))
    state, g = sim.state, sim.grid
    bonded_idx = np.flatnonzero(~g.free)
    east = g.tile.ravel()[bonded_idx] == 1  # rows of the east plate's bonded nodes
    base = sim._bonded_to.copy()
    omega = 2 * math.pi * frequency
    dt = 1e-3
    n_sub = max(1, math.ceil(dt / sim.substep - 1e-9))
    h = dt / n_sub
    fractions = np.arange(1, n_sub + 1) / n_sub

    def at(offset: float) -> np.ndarray:
        out = base.copy()
        out[east, 0] += offset
        return out

    def force_x() -> float:
        return float(state.reaction[bonded_idx[east], 0].sum()) * 1e-3  # mN → N

    # The static stiffness: hold a small extra stretch still, compare forces.
    def hold(offset: float, seconds: float = 0.2) -> float:
        pos = at(offset)
        for _ in range(round(seconds / dt)):
            advance(state, h, pos, pos, fractions, compiled=sim._compiled)
        return force_x()

    f_minus, f_plus = hold(-amplitude), hold(amplitude)
    static = (f_minus - f_plus) / (2 * amplitude * 1e-3)  # the strip pulls on the plate (−x)
    steps = round(periods / frequency / dt)
    start = round(1 / frequency / dt)
    xs, vs, fs = [], [], []
    for k in range(steps):
        t0, t1 = k * dt, (k + 1) * dt
        x0, x1 = amplitude * math.sin(omega * t0), amplitude * math.sin(omega * t1)
        advance(state, h, at(x0), at(x1), fractions, compiled=sim._compiled)
        if k >= start:
            # The reaction is the mean over the step: sample the motion at its middle.
            tm = 0.5 * (t0 + t1)
            xs.append(amplitude * math.sin(omega * tm) * 1e-3)
            vs.append(amplitude * omega * math.cos(omega * tm) * 1e-3)
            fs.append(-force_x())
    design = np.stack([np.ones(len(xs)), xs, vs], -1)
    (_, stiffness, damping), *_ = np.linalg.lstsq(design, np.asarray(fs), rcond=None)
    eta = material.loss(film)
    return {
        "stiffness": float(stiffness),
        "damping": float(damping),
        "loss_tangent": float(damping * omega / stiffness),
        "expected": eta * frequency / material.loss_frequency,
        "static": float(static),
    }
