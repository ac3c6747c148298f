"""The inextensible hanging curve of a material strip: a catenary of given arc length.

Theory of operation
-------------------
A strip of inextensible material of length L hangs under its own weight
between two edge points that are ``h`` apart horizontally and ``v`` apart
vertically (end B above end A by v). In the vertical plane through both
points, with x the horizontal distance from A, the curve is the catenary

    z(x) − z_A = a·[cosh((x − x₀)/a) − cosh(x₀/a)]
               = 2a·sinh((x − 2x₀)/(2a))·sinh(x/(2a)),

whose parameters follow from the length and the end points:

    √(L² − v²) = 2a·sinh(h/(2a)),      x₀ = h/2 − a·atanh(v/L).

With ξ = h/(2a) the first condition is ``sinh ξ / ξ = k``, k = √(L² − v²)/h.
When the chord √(h² + v²) reaches L (k ≤ 1) the strip is taut and straight.
``g(ξ) = log(sinh ξ/ξ) − log k`` is convex and increasing, and
ξ₀ = √(6(k − 1)) lies at or above its root (sinh ξ/ξ ≥ 1 + ξ²/6), so Newton's
method from ξ₀ converges monotonically; a fixed number of steps keeps it
vectorised and branch-free.

Units: mm. All functions broadcast over any leading shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["CatenaryParams", "catenary_offset", "solve_catenary"]

FloatArray = npt.NDArray[np.float64]

_NEWTON_STEPS = 8
_WARM_STEPS = 3
_WARM_TOL = 1e-12
# Below this ξ the strip is within micrometres of straight; treat as taut to
# keep the cancellation in coth ξ − 1/ξ out of the Newton step.
_XI_MIN = 1e-5
# The strip hangs (almost) vertically beyond this; cosh would overflow near 710.
_XI_MAX = 40.0
_H_MIN = 1e-9


@dataclass(frozen=True)
class CatenaryParams:
    """Solved strips, one per element: ``a`` (mm), ``x0`` (mm), ``h`` (mm),
    ``v`` (mm) and ``taut`` (bool: chord ≥ L, the strip is straight)."""

    a: FloatArray
    x0: FloatArray
    h: FloatArray
    v: FloatArray
    taut: npt.NDArray[np.bool_]


def solve_catenary(
    h: npt.ArrayLike, v: npt.ArrayLike, length: float, guess: npt.ArrayLike | None = None
) -> CatenaryParams:
    """Solve the catenary of arc length ``length`` spanning horizontal distance
    ``h`` ≥ 0 and rise ``v`` (mm) between its two ends.

    ``guess``: ξ = h/(2a) from a nearby solution (the same strip one pose
    update earlier). Newton then needs only :data:`_WARM_STEPS` steps; if that
    leaves any residual above tolerance the cold, always-convergent start is
    used instead, so a guess changes the cost, never the answer beyond 1e-12."""
    hh = np.maximum(np.asarray(h, dtype=np.float64), _H_MIN)
    vv = np.asarray(v, dtype=np.float64)
    hh, vv = np.broadcast_arrays(hh, vv)
    span2 = np.maximum(length * length - vv * vv, 0.0)
    k = np.sqrt(span2) / hh
    taut = k <= 1.0 + _XI_MIN**2 / 6.0
    kk = np.where(taut, 1.0 + _XI_MIN**2, k)
    log_k = np.log(kk)
    xi = None
    if guess is not None:
        xi = _newton(
            np.clip(np.asarray(guess, dtype=np.float64), _XI_MIN, _XI_MAX), log_k, _WARM_STEPS
        )
        residual = np.abs(np.log(np.sinh(xi) / xi) - log_k)
        if not np.all(residual[~taut] < _WARM_TOL):
            xi = None
    if xi is None:
        xi = _newton(np.minimum(np.sqrt(6.0 * (kk - 1.0)), _XI_MAX), log_k, _NEWTON_STEPS)
    a = hh / (2.0 * xi)
    ratio = np.clip(vv / length, -1.0 + 1e-12, 1.0 - 1e-12)
    x0 = hh / 2.0 - a * np.arctanh(ratio)
    return CatenaryParams(a=a, x0=x0, h=hh, v=vv, taut=taut)


def _newton(xi: FloatArray, log_k: FloatArray, steps: int) -> FloatArray:
    for _ in range(steps):
        g = np.log(np.sinh(xi) / xi) - log_k
        dg = 1.0 / np.tanh(xi) - 1.0 / xi
        xi = np.clip(xi - g / dg, _XI_MIN, _XI_MAX)
    return xi


def catenary_offset(params: CatenaryParams, t: npt.ArrayLike) -> FloatArray:
    """Height of the curve above end A at horizontal fraction ``t`` ∈ [0, 1] of
    the span (mm); straight (``v·t``) where the strip is taut."""
    tt = np.asarray(t, dtype=np.float64)
    x = tt * params.h
    a = params.a
    hanging = 2.0 * a * np.sinh((x - 2.0 * params.x0) / (2.0 * a)) * np.sinh(x / (2.0 * a))
    out: FloatArray = np.where(params.taut, params.v * tt, hanging)
    return out
