"""Reference solutions for a strip of material hanging between two level edges (validation).

Plane strain: a strip of unit width, arc length ``length`` between edges
``span`` apart at the same height, weight ``w`` per unit length and width
(N/m², i.e. ρ·t·g), optionally a line load ``p`` (N/m, across the width) at
mid-span.

* :func:`catenary_sag` — the inextensible membrane (no bending): the
  catenary, and with a mid-span load two catenary arcs meeting at a kink
  with the same horizontal tension H = w·a, the kink carrying p:
  a·sinh(x₀/a) = (L + p/w)/2 with x₀ = span/2 + a·asinh(p/(2wa)), sag
  a·(cosh(x₀/a) − cosh((span/2 − x₀)/a)).

Bending is not in these solutions: the validation compares them with the
sheet model with its bending stiffness switched off
(``SheetNumerics.bending_scale = 0``), and reports the real sheet's
difference as the effect of bending. (A clamped heavy elastica with the
film's D has several equilibria — hanging, and buckled upward — which is
the snap-through the paper reports; a single reference curve would hide that.)

Units: m, N (SI) — callers convert.
"""

from __future__ import annotations

import math

from sim.physics.catenary import catenary_offset, solve_catenary

__all__ = ["catenary_sag"]


def catenary_sag(span: float, length: float, w: float = 1.0, p: float = 0.0) -> float:
    """Mid-span sag (m) of the inextensible strip (see the module docstring)."""
    if p == 0.0:
        params = solve_catenary(span, 0.0, length)
        return float(-catenary_offset(params, 0.5))
    ratio = p / w

    def excess(a: float) -> float:
        x0 = span / 2 + a * math.asinh(ratio / (2 * a))
        return a * math.sinh(x0 / a) - (length + ratio) / 2

    lo, hi = 1e-6 * span, 1e3 * span
    for _ in range(200):  # bisection: excess decreases in a
        mid = math.sqrt(lo * hi)
        if excess(mid) > 0:
            lo = mid
        else:
            hi = mid
    a = math.sqrt(lo * hi)
    x0 = span / 2 + a * math.asinh(ratio / (2 * a))
    return a * (math.cosh(x0 / a) - math.cosh((span / 2 - x0) / a))
