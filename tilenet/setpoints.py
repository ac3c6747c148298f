"""Fixed-rate FOC setpoint generation for one tile's three legs.

The tile agent's loop calls :meth:`SetpointGenerator.tick` at its configured
rate (default 250 Hz) and hands the :class:`Setpoint` to its
:class:`tilenet.motor_driver.MotorDriver`. Commands (:meth:`move_to`,
:meth:`hold`, :meth:`vibrate`, :meth:`emergency_stop`, :meth:`release`)
change what later ticks emit. No asyncio, no clock: ``now`` (s) is passed in.

Units and frames: joint angles θ in rad (from the tile base plane, leg order
of :class:`tilenet.geometry.TileGeometry`), velocities rad/s, vibration
amplitude mm along r in the TILE frame, frequency Hz.

Modes
-----
``MOVE``     follow a :class:`tilenet.trajectory.JointTrajectory`; a new move
             mid-move is planned from the current sampled ``(q, v)``, so the
             velocity never jumps.
``HOLD``     brake at ``acc_max`` to rest (:func:`plan_stop`) and hold. From
             vibration: return to the vibration centre at the limits.
``VIBRATE``  finish the current move, then oscillate r by ``A·sin(2πf t)``
             about the target pose (exempt from ``acc_max``). At the command
             the IK is solved on a 257-point grid over ``[r − A, r + A]``;
             ``A`` is reduced, by bisection, until every grid point is
             within the θ limits. Each tick interpolates that table linearly
             (error < 1e-5 rad; an interpolation of in-limit values cannot
             leave the limits) — IK accuracy at a few µs per tick.
``ESTOP``    brake at ``acc_max`` and hold, latched: motion commands raise
             :class:`SetpointError` until :meth:`release`. From vibration the
             legs hold the last emitted angles at once.

Leaving vibration starts the next profile from the last emitted angles at
zero velocity: the oscillation's speed (up to ~10 rad/s at 10 mm, 10 Hz) is
beyond ``vel_max``, and braking from it at ``acc_max`` would run the legs far
past their limits.

The guard
---------
Every candidate setpoint passes one final check: finite, and within
``[theta_min, theta_max]``. Floating-point rounding (≤ 1e-9 rad, far below one
encoder count) is absorbed; anything else is a fault: the last valid setpoint
is held with zero feed-forward, the mode becomes ``HOLD`` and
``Setpoint.fault`` names the cause until the next accepted command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tilenet.geometry import TileGeometry
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles
from tilenet.trajectory import JointTrajectory, plan_hold, plan_move, plan_stop

__all__ = [
    "DEFAULT_RATE_HZ",
    "DEFAULT_VIBRATE_AMPLITUDE",
    "DEFAULT_VIBRATE_FREQUENCY",
    "Mode",
    "Setpoint",
    "SetpointError",
    "SetpointFault",
    "SetpointGenerator",
    "Vibration",
]

#: Default setpoint rate, Hz.
DEFAULT_RATE_HZ: Final[float] = 250.0
#: Default vibration amplitude along r, mm.
DEFAULT_VIBRATE_AMPLITUDE: Final[float] = 10.0
#: Default vibration frequency, Hz.
DEFAULT_VIBRATE_FREQUENCY: Final[float] = 10.0

FloatArray = NDArray[np.float64]

# Rounding allowance at the θ limits, rad (one encoder count is 3.8e-4 rad).
_LIMIT_TOL: Final[float] = 1e-9
# Intervals of the vibration's IK table over [r − A, r + A]; with ≤ 50 mm of
# travel the linear-interpolation error stays below 1e-5 rad (< 0.03 count).
_TABLE_INTERVALS: Final[int] = 256
_BISECT_STEPS: Final[int] = 30


class Mode(Enum):
    """What the generator is doing (see the module docstring)."""

    HOLD = "hold"
    MOVE = "move"
    VIBRATE = "vibrate"
    ESTOP = "estop"


class SetpointFault(IntEnum):
    """Why the guard refused a candidate setpoint (``NONE``: no fault)."""

    NONE = 0
    OUT_OF_LIMITS = 1
    NOT_FINITE = 2


class SetpointError(ValueError):
    """A command was refused; nothing changed.

    ``command`` names it, ``expected`` what was required, ``got`` what arrived.
    """

    def __init__(self, command: str, expected: str, got: object) -> None:
        self.command = command
        self.expected = expected
        self.got = got
        super().__init__(f"{command}: expected {expected}, got {got!r}")


@dataclass(frozen=True, slots=True, eq=False)
class Setpoint:
    """One tick's output: joint targets θ (3,) rad and feed-forward (3,) rad/s.

    ``moving``: a move or vibration is in progress (False once at rest).
    ``fault``: the guard's verdict for this tick or a latched earlier one.
    """

    theta: FloatArray
    velocity_ff: FloatArray
    moving: bool
    mode: Mode
    fault: SetpointFault


@dataclass(frozen=True, slots=True, eq=False)
class Vibration:
    """An active vibration: centre pose (tile frame, rad, rad, mm), amplitude mm, Hz.

    ``requested_amplitude`` is what was asked; ``amplitude`` what the θ limits
    allow; oscillation phase 0 is at ``start`` (s). ``table`` (257, 3) rad
    holds the IK solutions at r = r_centre + amplitude·u for u evenly spaced
    over [−1, 1].
    """

    delta: float
    phi: float
    r: float
    amplitude: float
    requested_amplitude: float
    frequency: float
    start: float
    centre_theta: FloatArray
    table: FloatArray


class SetpointGenerator:
    """Trajectory, vibration and the limit guard for one tile.

    ``theta0`` (3,) rad is where the legs are at ``now``; it must lie within
    the limits. ``vel_max``/``acc_max`` default to the tile's.
    """

    def __init__(
        self,
        tile: TileGeometry,
        theta0: ArrayLike,
        now: float,
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        vel_max: float | None = None,
        acc_max: float | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise SetpointError("SetpointGenerator", "rate_hz finite and > 0", rate_hz)
        self.tile = tile
        self.rate_hz = float(rate_hz)
        self.vel_max = float(tile.vel_max if vel_max is None else vel_max)
        self.acc_max = float(tile.acc_max if acc_max is None else acc_max)
        self._lo = tile.theta_min
        self._hi = tile.theta_max
        theta = self._check_theta("SetpointGenerator", theta0)
        self._mode = Mode.HOLD
        self._traj: JointTrajectory = plan_hold(theta)
        self._t_start = float(now)
        self._vib: Vibration | None = None
        self._fault = SetpointFault.NONE
        self._last_theta = theta.copy()
        self._last_theta.setflags(write=False)
        self._zero = np.zeros(3)
        self._zero.setflags(write=False)
        self._rest: Setpoint | None = None

    # --- state ---------------------------------------------------------------

    @property
    def period(self) -> float:
        """Setpoint period, s."""
        return 1.0 / self.rate_hz

    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def fault(self) -> SetpointFault:
        return self._fault

    @property
    def estopped(self) -> bool:
        """The emergency-stop latch is set."""
        return self._mode is Mode.ESTOP

    @property
    def trajectory(self) -> JointTrajectory:
        """The profile being followed (relative to :attr:`trajectory_start`)."""
        return self._traj

    @property
    def trajectory_start(self) -> float:
        """Start time of :attr:`trajectory`, s."""
        return self._t_start

    @property
    def target(self) -> FloatArray:
        """Where the current profile comes to rest, rad."""
        return self._traj.q_end

    @property
    def vibration(self) -> Vibration | None:
        return self._vib

    @property
    def last_theta(self) -> FloatArray:
        """The last setpoint emitted (or the initial angles), rad, read-only."""
        return self._last_theta

    def arrival_time(self) -> float:
        """When the current profile comes to rest, s (on the caller's clock)."""
        return self._t_start + self._traj.duration

    # --- commands ------------------------------------------------------------

    def move_to(self, theta_target: ArrayLike, now: float) -> JointTrajectory:
        """Move to ``theta_target`` (3,) rad, blending from the current motion.

        Raises :class:`SetpointError` if the target is outside the θ limits
        or not finite, or while the emergency stop is latched.
        """
        target = self._check_theta("move_to", theta_target)
        self._refuse_if_estopped("move_to")
        q, v = self._state(now)
        self._start(Mode.MOVE, plan_move(q, v, target, self.vel_max, self.acc_max), now)
        return self._traj

    def hold(self, now: float) -> None:
        """Brake to rest at ``acc_max`` and hold (from vibration: back to its centre)."""
        if self._mode is Mode.ESTOP:
            return
        if self._vib is not None and now >= self._vib.start:
            centre = self._vib.centre_theta
            traj = plan_move(self._last_theta, self._zero, centre, self.vel_max, self.acc_max)
        else:
            q, v = self._state(now)
            traj = plan_stop(q, v, self.acc_max)
        self._start(Mode.HOLD, traj, now)

    def emergency_stop(self, now: float) -> None:
        """Brake at ``acc_max`` and hold, latched until :meth:`release`."""
        if self._mode is Mode.ESTOP:
            return
        if self._vib is not None and now >= self._vib.start:
            traj = plan_hold(self._last_theta)
        else:
            q, v = self._state(now)
            traj = plan_stop(q, v, self.acc_max)
        self._start(Mode.ESTOP, traj, now)

    def release(self, now: float) -> None:
        """Clear the emergency-stop latch and any fault; hold where the legs are."""
        if self._mode is Mode.ESTOP or self._fault is not SetpointFault.NONE:
            q, v = self._state(now)
            self._start(Mode.HOLD, plan_stop(q, v, self.acc_max), now)

    def vibrate(
        self,
        now: float,
        amplitude: float = DEFAULT_VIBRATE_AMPLITUDE,
        frequency: float = DEFAULT_VIBRATE_FREQUENCY,
    ) -> Vibration:
        """Oscillate r by ``amplitude`` mm at ``frequency`` Hz about the target pose.

        The current move (if any) finishes first. Returns the :class:`Vibration`
        with the amplitude actually used (reduced so no leg leaves its limits;
        0 if the target sits on a limit).
        """
        if not (math.isfinite(amplitude) and amplitude >= 0):
            raise SetpointError("vibrate", "amplitude finite and ≥ 0 mm", amplitude)
        nyquist = self.rate_hz / 2
        if not (math.isfinite(frequency) and 0 < frequency <= nyquist):
            raise SetpointError("vibrate", f"frequency in (0, {nyquist}] Hz", frequency)
        self._refuse_if_estopped("vibrate")
        if self._vib is not None and now >= self._vib.start:
            centre = self._vib.centre_theta
            traj = plan_move(self._last_theta, self._zero, centre, self.vel_max, self.acc_max)
        else:
            q, v = self._state(now)
            centre = self._traj.q_end
            traj = plan_move(q, v, centre, self.vel_max, self.acc_max)
        delta, phi, r = (float(x) for x in pose_from_joint_angles(centre, self.tile))
        allowed = self._allowed_amplitude(delta, phi, r, float(amplitude))
        table = self._cycle_table(delta, phi, r, allowed)
        if table is None:  # the centre itself is not reachable: no oscillation
            allowed = 0.0
            table = np.repeat(traj.q_end[None, :], _TABLE_INTERVALS + 1, axis=0)
        table.setflags(write=False)
        vib = Vibration(
            delta=delta,
            phi=phi,
            r=r,
            amplitude=allowed,
            requested_amplitude=float(amplitude),
            frequency=float(frequency),
            start=now + traj.duration,
            centre_theta=traj.q_end,
            table=table,
        )
        self._start(Mode.VIBRATE, traj, now)
        self._vib = vib
        return vib

    # --- the tick --------------------------------------------------------------

    def tick(self, now: float) -> Setpoint:
        """The setpoint for time ``now`` (s): θ (3,) rad and feed-forward (3,) rad/s."""
        vib = self._vib
        if vib is not None and now >= vib.start:
            theta, vel = self._vibration_at(vib, now)
            return self._guard(theta, vel, True)
        t = now - self._t_start
        traj = self._traj
        if t >= traj.duration:
            if self._rest is not None:
                return self._rest
            return self._guard(traj.q_end.tolist(), [0.0, 0.0, 0.0], False)
        theta, vel = traj.sample_floats(t)
        return self._guard(theta, vel, True)

    # --- internals -------------------------------------------------------------

    def _guard(self, theta: list[float], vel: list[float], moving: bool) -> Setpoint:
        """The final check every candidate passes (plain floats: this runs every tick)."""
        lo, hi = self._lo, self._hi
        t0, t1, t2 = theta
        v0, v1, v2 = vel
        # NaN and ±inf both make the sum non-finite.
        if not math.isfinite(t0 + t1 + t2 + v0 + v1 + v2):
            return self._trip(SetpointFault.NOT_FINITE)
        tol = _LIMIT_TOL
        if min(t0, t1, t2) < lo - tol or max(t0, t1, t2) > hi + tol:
            return self._trip(SetpointFault.OUT_OF_LIMITS)
        # rounding only: tol is far below one encoder count
        out = np.array((min(max(t0, lo), hi), min(max(t1, lo), hi), min(max(t2, lo), hi)))
        out.setflags(write=False)
        self._last_theta = out
        if moving:
            ff = np.array((v0, v1, v2))
            ff.setflags(write=False)
            return Setpoint(out, ff, True, self._mode, self._fault)
        sp = Setpoint(out, self._zero, False, self._mode, self._fault)
        self._rest = sp
        return sp

    def _trip(self, fault: SetpointFault) -> Setpoint:
        self._fault = fault
        self._vib = None
        if self._mode is not Mode.ESTOP:
            self._mode = Mode.HOLD
        self._traj = plan_hold(self._last_theta)
        sp = Setpoint(self._last_theta, self._zero, False, self._mode, fault)
        self._rest = sp
        return sp

    def _start(self, mode: Mode, traj: JointTrajectory, now: float) -> None:
        self._mode = mode
        self._traj = traj
        self._t_start = float(now)
        self._vib = None
        self._rest = None
        self._fault = SetpointFault.NONE

    def _state(self, now: float) -> tuple[FloatArray, FloatArray]:
        """Current commanded (q, v) to blend from."""
        if self._vib is not None and now >= self._vib.start:
            return self._last_theta.copy(), np.zeros(3)
        if self._fault is not SetpointFault.NONE:
            return self._last_theta.copy(), np.zeros(3)
        return self._traj.sample(now - self._t_start)

    def _refuse_if_estopped(self, command: str) -> None:
        if self._mode is Mode.ESTOP:
            raise SetpointError(command, "emergency stop released first", "estop latched")

    def _check_theta(self, command: str, value: ArrayLike) -> FloatArray:
        theta = np.asarray(value, dtype=np.float64)
        if theta.shape != (3,):
            raise SetpointError(command, "θ of shape (3,)", theta.shape)
        if not np.all(np.isfinite(theta)):
            raise SetpointError(command, "finite θ", theta.tolist())
        if np.any(theta < self._lo) or np.any(theta > self._hi):
            raise SetpointError(
                command, f"θ within [{self._lo:.6f}, {self._hi:.6f}] rad", theta.tolist()
            )
        return theta.copy()

    def _cycle_table(
        self, delta: float, phi: float, r: float, amplitude: float
    ) -> FloatArray | None:
        """IK on the grid r + amplitude·u, u ∈ [−1, 1]; None if any point fails."""
        rs = r + amplitude * np.linspace(-1.0, 1.0, _TABLE_INTERVALS + 1)
        sol = joint_angles_from_pose(delta, phi, rs, self.tile)
        if not bool(np.all(sol.ok)):
            return None
        return np.asarray(sol.theta, dtype=np.float64)

    def _allowed_amplitude(self, delta: float, phi: float, r: float, requested: float) -> float:
        if self._cycle_table(delta, phi, r, requested) is not None:
            return requested
        if self._cycle_table(delta, phi, r, 0.0) is None:
            return 0.0
        lo, hi = 0.0, requested
        for _ in range(_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            if self._cycle_table(delta, phi, r, mid) is not None:
                lo = mid
            else:
                hi = mid
        return lo

    def _vibration_at(self, vib: Vibration, now: float) -> tuple[list[float], list[float]]:
        if vib.amplitude == 0.0:
            return vib.centre_theta.tolist(), [0.0, 0.0, 0.0]
        w = 2 * math.pi * vib.frequency
        phase = w * (now - vib.start)
        x = (math.sin(phase) + 1.0) * (0.5 * _TABLE_INTERVALS)
        j = min(int(x), _TABLE_INTERVALS - 1)
        frac = x - j
        a0, a1, a2 = vib.table[j].tolist()
        b0, b1, b2 = vib.table[j + 1].tolist()
        # dθ/dt = (dθ/dr)·(dr/dt), dθ/dr from the table's local slope
        dr_dt = vib.amplitude * w * math.cos(phase)
        k = dr_dt * _TABLE_INTERVALS / (2 * vib.amplitude)
        d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
        return (
            [a0 + frac * d0, a1 + frac * d1, a2 + frac * d2],
            [k * d0, k * d1, k * d2],
        )
