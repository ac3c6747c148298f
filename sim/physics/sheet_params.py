"""Physical parameters of the deformable sheet, each with its source, and what follows from them.

The paper (Materials and Methods) gives: a 1.5 mm Linatex natural-rubber
layer, E ≈ 2 MPa (Discussion), with a 0.1 mm PVC film bonded by acrylic
adhesive on selected regions (its Fig. 2(c)); L = 150 mm of material between
tiles, D = 261 mm, 150 mm plates. Everything else is a published typical
value or a stated assumption, with the band the validation bench
(``bench/physics_sheet.py``) sweeps for sensitivity:

=====================  ==========  ===========================================
parameter              value       source
=====================  ==========  ===========================================
rubber E               2.0 MPa     paper
rubber ν               0.45        assumption (paper gives none); the lattice
                                   realises 1/3, see :mod:`sheet_grid`
rubber thickness       1.5 mm      paper
rubber density         930 kg/m³   natural rubber, SG 0.93 (Thermopedia,
                                   "Natural rubber")
rubber loss factor η   0.05        natural rubber tan δ 0.02–0.10 at 1–10 Hz,
                                   room temperature (Gent, *Engineering with
                                   Rubber*, 3rd ed., 2012); band 0.02–0.15
PVC film E             3.0 GPa     rigid PVC, 2.4–4.1 GPa (handbook range)
PVC thickness          0.1 mm      paper
PVC density            1380 kg/m³  rigid PVC, 1.3–1.45 g/cm³
PVC loss factor        0.02        rigid PVC well below its Tg (~80 °C):
                                   tan δ 0.01–0.03 (assumption in that range)
loss reference         10 Hz       where the Kelvin–Voigt damping equals η:
                                   the paper's 10 Hz unsticking oscillation,
                                   the fastest motion the array makes
PVC layout             plates and  assumption: Fig. 2(c) is not in our copy;
                       strips      the text says the film lowers friction and
                                   stiffens, so it is left off where the sheet
                                   must stretch in two directions (the centre
                                   squares, Discussion)
μ object on bare       0.8 / 0.7   assumption: dry rubber on smooth hard
rubber (static/kin.)               plastics is quoted 0.6–1.0; on PVC the
                                   object's own ObjectSpec μ (0.35 / 0.30)
outer edges            free        assumption: the sheet ends flush with the
                                   array's outer plate edges, unattached
                                   (``margin`` mm of overhang, default 0)
floor                  z = 0       the base plane; sheet and objects cannot
                                   pass it (the plates are ~100 mm above)
=====================  ==========  ===========================================

Derived (:class:`SheetMaterial`): membrane stiffness E·t (rubber 3.0 kN/m;
with film 303 kN/m), bending stiffness D from the laminate's neutral axis
(rubber 0.71 mN·m; with film 3.4 mN·m: the stiff film pulls the neutral axis
to itself, 0.8 mm off the rubber's mid-plane), areal density ρ·t (rubber
1.40 kg/m², with film 1.53 kg/m²).

Units: SI here (Pa, m, kg/m³, Hz) unless marked mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.physics.layout import PieceKind

__all__ = ["SheetMaterial", "SheetNumerics"]


@dataclass(frozen=True)
class SheetMaterial:
    """The sheet's material and contact parameters (see the module table)."""

    rubber_young: float = 2.0e6
    rubber_poisson: float = 0.45
    rubber_thickness: float = 1.5e-3
    rubber_density: float = 930.0
    rubber_loss: float = 0.05
    pvc_young: float = 3.0e9
    pvc_poisson: float = 0.38
    pvc_thickness: float = 0.1e-3
    pvc_density: float = 1380.0
    pvc_loss: float = 0.02
    loss_frequency: float = 10.0
    #: Which regions carry the PVC film.
    pvc_on: frozenset[PieceKind] = frozenset({PieceKind.PLATE, PieceKind.STRIP})
    #: Friction of a printed object on bare rubber (static, kinetic).
    mu_rubber_static: float = 0.8
    mu_rubber_kinetic: float = 0.7

    def __post_init__(self) -> None:
        positive = {
            "rubber_young": self.rubber_young,
            "rubber_thickness": self.rubber_thickness,
            "rubber_density": self.rubber_density,
            "pvc_young": self.pvc_young,
            "pvc_thickness": self.pvc_thickness,
            "pvc_density": self.pvc_density,
            "loss_frequency": self.loss_frequency,
        }
        bad = {k: v for k, v in positive.items() if not (math.isfinite(v) and v > 0)}
        if bad:
            raise ValueError(f"sheet parameters must be finite and > 0, got {bad}")
        if not (0 <= self.rubber_loss < 1 and 0 <= self.pvc_loss < 1):
            raise ValueError(
                f"loss factors must be in [0, 1), got {self.rubber_loss}, {self.pvc_loss}"
            )
        if not (0 <= self.mu_rubber_kinetic <= self.mu_rubber_static):
            raise ValueError(
                "rubber friction must satisfy 0 <= kinetic <= static, got "
                f"{self.mu_rubber_kinetic}, {self.mu_rubber_static}"
            )

    def membrane_stiffness(self, pvc: bool) -> float:
        """In-plane stiffness E·t of the sheet (with the film if ``pvc``), N/m."""
        k = self.rubber_young * self.rubber_thickness
        return k + self.pvc_young * self.pvc_thickness if pvc else k

    def bending_stiffness(self, pvc: bool) -> float:
        """Plate bending stiffness D, N·m: Σ E'ᵢ·(tᵢ³/12 + tᵢ·(zᵢ − z̄)²) over the
        layers, E' = E/(1 − ν²), z̄ the neutral axis (classical laminate theory)."""
        layers = [(self.rubber_young, self.rubber_poisson, self.rubber_thickness)]
        if pvc:
            layers.append((self.pvc_young, self.pvc_poisson, self.pvc_thickness))
        z, mids = 0.0, []
        for _, _, t in layers:
            mids.append(z + t / 2)
            z += t
        stiff = [e / (1 - nu * nu) for e, nu, _ in layers]
        z_bar = sum(s * t * m for s, (_, _, t), m in zip(stiff, layers, mids, strict=True)) / sum(
            s * t for s, (_, _, t) in zip(stiff, layers, strict=True)
        )
        return sum(
            s * (t**3 / 12 + t * (m - z_bar) ** 2)
            for s, (_, _, t), m in zip(stiff, layers, mids, strict=True)
        )

    def areal_density(self, pvc: bool) -> float:
        """Mass per area, kg/m²."""
        rho = self.rubber_density * self.rubber_thickness
        return rho + self.pvc_density * self.pvc_thickness if pvc else rho

    def loss(self, pvc: bool) -> float:
        """Loss factor of the region: the film's where it is bonded (it stores
        almost all the strain energy there), else the rubber's."""
        return self.pvc_loss if pvc else self.rubber_loss


@dataclass(frozen=True)
class SheetNumerics:
    """Discretisation (not physics): ``cell`` target grid pitch, mm (each plate
    and each gap is split into whole cells of about this size); ``substep``
    longest XPBD substep, s; ``margin`` mm of free sheet beyond the outer plate
    edges (an assumption, see the module table); ``floor`` height, mm;
    ``accel_tau`` s, the low-pass on the surface acceleration an object feels
    (as in :class:`~sim.physics.Surface25D`); ``settle`` s of sagging before
    time 0; ``bending_scale`` multiplies the bending stiffness (a validation
    switch: 0 leaves a pure membrane, to compare with the catenary);
    ``buckling``: springs carry no more compression than the material they
    stand for buckles at (:mod:`~sim.physics.sheet_grid`, *Compression*);
    False resists compression as stiffly as tension (for comparison);
    ``rubber_bending``: the bare rubber resists bending (its own D) and
    compression up to its buckling load, like the laminate; False (default)
    makes it a tension-field membrane (:mod:`~sim.physics.sheet_grid`,
    *Bare rubber*)."""

    cell: float = 15.0
    substep: float = 5e-4
    margin: float = 0.0
    floor: float = 0.0
    accel_tau: float = 0.005
    settle: float = 1.0
    bending_scale: float = 1.0
    buckling: bool = True
    rubber_bending: bool = False

    def __post_init__(self) -> None:
        if not (self.cell > 0 and self.substep > 0 and self.margin >= 0 and self.settle >= 0):
            raise ValueError(
                "cell (mm) and substep (s) must be > 0, margin (mm) and settle (s) >= 0, "
                f"got {self.cell}, {self.substep}, {self.margin}, {self.settle}"
            )
