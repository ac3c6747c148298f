"""Move duration as the spec defines it: a synchronised trapezoid in joint space.

Each leg alone would move |Δθᵢ| from rest to rest with speed ≤ vel_max and
acceleration ≤ acc_max in the time of a trapezoidal (or, for short moves,
triangular) profile; the three legs are synchronised to arrive together, so the
move takes as long as the slowest leg.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["move_time_s", "trapezoid_time_s"]


def trapezoid_time_s(distance: float, vel_max: float, acc_max: float) -> float:
    """Rest-to-rest time over ``distance`` rad with limits ``vel_max`` rad/s, ``acc_max`` rad/s²."""
    if not (vel_max > 0 and acc_max > 0):
        raise ValueError(f"limits must be > 0, got vel_max={vel_max}, acc_max={acc_max}")
    d = abs(distance)
    if d * acc_max >= vel_max * vel_max:  # reaches vel_max: accelerate, cruise, decelerate
        return d / vel_max + vel_max / acc_max
    return 2.0 * math.sqrt(d / acc_max)


def move_time_s(
    theta_from: Sequence[float], theta_to: Sequence[float], vel_max: float, acc_max: float
) -> float:
    """Duration of a synchronised joint move from ``theta_from`` to ``theta_to`` (rad), s."""
    if len(theta_from) != len(theta_to):
        raise ValueError(f"{len(theta_from)} start angles but {len(theta_to)} targets")
    return max(
        (
            trapezoid_time_s(b - a, vel_max, acc_max)
            for a, b in zip(theta_from, theta_to, strict=True)
        ),
        default=0.0,
    )
