"""Pushing an object toward a point on one tile: a PID on tilt.

Paper ("Controller"): on entering a tile region the object is centred before
continuing; "a PID controller was implemented to adjust tile φ to tilt objects
towards the centre, with δ set by taking the relative angle between the object
and centre". The same law positions an object at any point of a tile's
end-effector (point-to-point).

Theory: the error is the distance e = |goal − object| (mm, array frame). The
plate slopes down toward δ (its normal leans toward δ under both plate
models), so δ = atan2(goal − object) makes the object slide toward the goal and
φ = kp·e + ki·∫e dt + kd·de/dt (clipped to [0, φ_max]) sets how hard. The
derivative acts on the measured distance (no kick when the goal changes), the
integral is bounded (anti-windup) and frozen while the output saturates, and
inside the dead band the plate is laid flat so the object can settle.

Sans-I/O: :meth:`CentringPID.update` takes the loop time; nothing here reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tilenet.control.config import CentringGains

__all__ = ["CentringOutput", "CentringPID"]


@dataclass(frozen=True, slots=True)
class CentringOutput:
    """One PID update: the tilting tile's pose and the error it answered.

    ``pose`` is (δ rad array frame, φ rad polar angle, r mm); ``distance_mm`` the
    object's distance from the goal.
    """

    pose: tuple[float, float, float]
    distance_mm: float


class CentringPID:
    """PID from the object-to-goal distance (mm) to the tilt φ (rad) of one tile."""

    def __init__(self, gains: CentringGains) -> None:
        self.gains = gains
        self._integral = 0.0
        self._last_t: float | None = None
        self._last_e: float | None = None
        self._last_delta = 0.0

    def reset(self) -> None:
        """Forget the integral and the derivative history (a new goal or tile)."""
        self._integral = 0.0
        self._last_t = None
        self._last_e = None

    def update(
        self, now: float, obj: tuple[float, float], goal: tuple[float, float]
    ) -> CentringOutput:
        """The pose for the tilting tile at loop time ``now`` (s).

        ``obj`` and ``goal`` are (x, y) mm in the array frame.
        """
        g = self.gains
        ex, ey = goal[0] - obj[0], goal[1] - obj[1]
        e = math.hypot(ex, ey)
        dt = 0.0 if self._last_t is None else max(0.0, now - self._last_t)
        de = 0.0 if self._last_e is None or dt <= 0 else (e - self._last_e) / dt
        self._last_t, self._last_e = now, e
        if e <= g.deadband_mm:
            self._integral = 0.0
            return CentringOutput((self._last_delta, 0.0, g.r_mm), e)
        delta = math.atan2(ey, ex) % (2 * math.pi)
        self._last_delta = delta
        trial = self._integral + e * dt
        lim = g.integral_limit_mm_s
        trial = max(-lim, min(lim, trial))
        raw = g.kp_rad_per_mm * e + g.ki_rad_per_mm_s * trial + g.kd_rad_s_per_mm * de
        phi = max(0.0, min(g.phi_max_rad, raw))
        if phi == raw:  # integrate only while not saturated (anti-windup)
            self._integral = trial
        return CentringOutput((delta, phi, g.r_mm), e)
