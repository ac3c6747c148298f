"""Motor fault detection: an implausible encoder or a stalled leg sends the tile to safe hold.

Two rules, checked once per setpoint period after the encoders are read
(:func:`tilenet.agent.setpoint_loop.tick`), per leg i, on joint angles (rad,
tile frame, under the driver's calibration):

**Encoder fault** (``Fault.ENCODER``) — the reading θᵢ(k) is

* *invalid*: not a finite number (the HAL reports an AS5048A error flag or an
  SPI parity error as NaN), or
* *a jump*: ``|wrap(θᵢ(k) − θᵢ(k−1))| > ω_phys · (t(k) − t(k−1)) + slack``:
  the leg moved further between two readings than the mechanism can
  (:func:`encoder_implausible`). ``t`` are the reading times actually seen, so
  a late tick widens the bound instead of tripping.

**Stall** (``Fault.MOTOR``) — the following error ``|wrap(θ_cmd,i − θᵢ)|``
stayed above ``stall_error`` for ``stall_time`` or longer, while the motors
are energised (:func:`stall_step`). An encoder that stopped updating while the
leg was commanded to move is indistinguishable at the tile and trips this rule.

Constants (:data:`MOTOR_FAULT_LIMITS`, one place; the C port copies them):

* ``max_joint_speed`` ω_phys = 40 rad/s: twice SimpleFOC's default
  ``velocity_limit`` (20 rad/s, the speed the angle loop never commands past),
  assumed to bound a leg back-driven by the sheet or an impact. At 250 Hz the
  jump bound is 40 · 0.004 + slack = 0.161 rad (420 counts): a corrupted
  reading in bits 9–13 (≥ 512 counts) trips on the first tick. Sensitivity:
  the bound is linear in ω_phys — halving it (20 rad/s, 0.081 rad) would also
  catch bit 8 but trip on a leg knocked faster than the motor's own limit.
* ``encoder_slack`` = 2 counts (2 · 2π/16384 = 0.77 mrad): one count of
  quantisation at each of the two readings.
* ``stall_error`` = 0.1 rad (5.7°, 261 counts, 8 % of the 0…7π/18 range).
  In normal motion the following error is the angle loop's lag behind a
  feed-forward trajectory: measured on the simulated SimpleFOC motor
  (``sim.motor_bank`` defaults) over full-range moves at the default
  VEL_MAX/ACC_MAX it stays under 0.01 rad (``tests/test_motor_faults.py``
  asserts < stall_error / 5); without feed-forward the lag at speed v would be
  v / P_angle (P_angle = 20 1/s: 0.09 rad at the 1.8 rad/s peak of a full
  default move), so even a driver that ignores feed-forward stays below it.
* ``stall_time`` = 0.2 s = 4 time constants of the angle loop (1/P_angle =
  50 ms): a transient push beyond ``stall_error`` (a knock, a neighbour's
  pull) decays to e⁻⁴ ≈ 2 % of itself in that time, so only a persistent error
  trips. A leg jammed while the setpoint moves at v reaches the bound after
  stall_error / v (56 ms at 1.8 rad/s) and trips stall_time later; a stalled
  motor pushes at its current limit for at most that long. Sensitivity:
  detection latency is linear in stall_time; halving it (0.1 s = 2 time
  constants) leaves a knock 13 % of its size when it would trip.

After a trip the fault latches (the tile holds the last valid reading, motion
requests are refused LATCHED) until :meth:`MotorWatch.resume` — the Resume
request — finds the cause gone (docs/protocol.md §8; see that method).

The rule functions are pure (inputs → verdict); :class:`MotorWatch` is the
plain data the tile keeps between periods (the firmware's ``struct
motor_watch``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Final, Protocol, runtime_checkable

from firmware_proto.enums import Fault, MotorFaultKind
from tilenet.motor_driver import ENCODER_LSB

__all__ = [
    "MOTOR_FAULT_LIMITS",
    "NO_JOINT",
    "FaultInjectable",
    "MotorFaultLimits",
    "MotorWatch",
    "encoder_implausible",
    "stall_step",
]

_TWO_PI: Final[float] = 2 * math.pi
#: ``MotorWatch.joint`` when no leg has faulted.
NO_JOINT: Final[int] = -1

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class MotorFaultLimits:
    """The bounds of the two rules (SI units; see the module docstring for each value)."""

    #: Fastest a leg can physically turn, rad/s (jump bound per second).
    max_joint_speed: float = 40.0
    #: Quantisation allowance of the jump bound, rad (2 encoder counts).
    encoder_slack: float = 2 * ENCODER_LSB
    #: Following error beyond which a leg may be stalled, rad.
    stall_error: float = 0.1
    #: How long the following error must stay beyond ``stall_error``, s.
    stall_time: float = 0.2

    def __post_init__(self) -> None:
        for name in ("max_joint_speed", "encoder_slack", "stall_error", "stall_time"):
            value = getattr(self, name)
            if not value > 0:  # inf allowed: a rule switched off (tests, faulty variants)
                raise ValueError(f"MotorFaultLimits.{name}: expected a value > 0, got {value!r}")

    def without_stall_detection(self) -> MotorFaultLimits:
        """These limits with a stall that never trips (a faulty variant's)."""
        return replace(self, stall_time=math.inf)


#: The limits every conforming tile uses.
MOTOR_FAULT_LIMITS: Final[MotorFaultLimits] = MotorFaultLimits()


def _wrapped_abs(diff: float) -> float:
    """|diff| after wrapping into [−π, π), rad."""
    return abs((diff + math.pi) % _TWO_PI - math.pi)


def _all_within(previous: Vec3, commanded: Vec3, reading: Vec3, jump: float, error: float) -> bool:
    """Both rules pass for every leg: each ``|wrap(reading − previous)| ≤ jump`` and
    each ``|wrap(commanded − reading)| ≤ error`` (rad). The same arithmetic as
    :func:`encoder_implausible` and :func:`stall_step`, inlined: False (never a
    wrong True) for a NaN or infinite reading, whose comparisons are all False."""
    pi, tau = math.pi, _TWO_PI
    p0, p1, p2 = previous
    c0, c1, c2 = commanded
    r0, r1, r2 = reading
    return (
        abs((r0 - p0 + pi) % tau - pi) <= jump
        and abs((r1 - p1 + pi) % tau - pi) <= jump
        and abs((r2 - p2 + pi) % tau - pi) <= jump
        and abs((c0 - r0 + pi) % tau - pi) <= error
        and abs((c1 - r1 + pi) % tau - pi) <= error
        and abs((c2 - r2 + pi) % tau - pi) <= error
    )


def encoder_implausible(
    previous: float | None, reading: float, dt: float, limits: MotorFaultLimits
) -> bool:
    """The encoder rule for one leg: ``reading`` (rad) is invalid, or a jump from
    ``previous`` (rad, None at the first reading) over ``dt`` s."""
    if not math.isfinite(reading):
        return True
    if previous is None:
        return False
    return _wrapped_abs(reading - previous) > limits.max_joint_speed * dt + limits.encoder_slack


def stall_step(
    over_since: float | None,
    commanded: float,
    measured: float,
    now: float,
    limits: MotorFaultLimits,
) -> tuple[float | None, bool]:
    """The stall rule for one leg at loop time ``now`` (s).

    ``over_since`` is when the following error last went beyond the bound (None
    while within it). Returns the new ``over_since`` and whether the leg stalled.
    """
    if _wrapped_abs(commanded - measured) <= limits.stall_error:
        return None, False
    start = now if over_since is None else over_since
    return start, now - start >= limits.stall_time


@dataclass(slots=True)
class MotorWatch:
    """What the tile keeps between periods for the two rules, and the latched fault."""

    limits: MotorFaultLimits = MOTOR_FAULT_LIMITS
    #: The last valid reading (rad) and its loop time (s); None before the first.
    last_reading: Vec3 | None = None
    last_time: float = 0.0
    #: Per leg: loop time the following error went beyond the bound, or None.
    over_since: list[float | None] = field(default_factory=lambda: [None, None, None])
    #: Latched fault bits (Fault.ENCODER, Fault.MOTOR), NONE when healthy.
    fault: Fault = Fault.NONE
    #: The leg (0..2) that tripped, or NO_JOINT.
    joint: int = NO_JOINT
    #: How many times a fault latched since start.
    trips: int = 0

    def check(
        self, commanded: Vec3, reading: Vec3, now: float, energised: Callable[[], bool]
    ) -> Fault:
        """Apply both rules to this period's command and reading (rad, loop s).

        Returns the fault that latched now (NONE otherwise; nothing is checked
        while a fault is latched). A valid reading becomes ``last_reading``.
        ``energised()`` (the driver's state) is asked only when a leg would trip:
        unpowered motors cannot follow, so their error is not a stall.
        """
        if self.fault:
            return Fault.NONE
        limits = self.limits
        previous = self.last_reading
        dt = now - self.last_time
        if previous is not None and _all_within(
            previous,
            commanded,
            reading,
            limits.max_joint_speed * dt + limits.encoder_slack,
            limits.stall_error,
        ):
            # The usual period, decided in one call (this runs every tick of every
            # tile): both rules pass, so every leg's following error is within.
            self.last_reading = reading
            self.last_time = now
            over = self.over_since
            over[0] = over[1] = over[2] = None
            return Fault.NONE
        for i in range(3):
            last = None if previous is None else previous[i]
            if encoder_implausible(last, reading[i], dt, limits):
                return self._latch(Fault.ENCODER, i)
        self.last_reading = reading
        self.last_time = now
        over = self.over_since
        for i in range(3):
            since, stalled = stall_step(over[i], commanded[i], reading[i], now, limits)
            over[i] = since
            if stalled:
                if energised():
                    return self._latch(Fault.MOTOR, i)
                over[i] = None
        return Fault.NONE

    def _latch(self, fault: Fault, joint: int) -> Fault:
        self.fault = fault
        self.joint = joint
        self.trips += 1
        self.over_since = [None, None, None]
        return fault

    def rebase(self, reading: Vec3, now: float) -> None:
        """A new hold or calibration: the jump check restarts from ``reading`` (if
        valid), following errors from zero. A latched fault stays."""
        if all(math.isfinite(x) for x in reading):
            self.last_reading = reading
            self.last_time = now
        self.over_since = [None, None, None]

    def resume(self, reading: Vec3, held: Vec3, now: float) -> bool:
        """Resume: clear the latch if the cause is gone; True when no fault remains.

        ENCODER clears only when every ``reading`` at Resume (rad) is valid
        (finite) and within ``stall_error`` of the angle the tile has held since
        the trip (``held``, its last valid reading): the encoder agrees again
        with where the leg was left. A reading that stays offset (a slipped
        magnet, a bit stuck) keeps the fault until the cause is repaired. MOTOR
        always clears: the tile holds its measured angles, so the following
        error restarts from zero and a leg still jammed trips again
        ``stall_time`` after its next move's error passes ``stall_error``.
        """
        if not self.fault:
            return True
        if self.fault & Fault.ENCODER and not all(
            math.isfinite(x) and _wrapped_abs(x - h) <= self.limits.stall_error
            for x, h in zip(reading, held, strict=True)
        ):
            return False
        self.fault = Fault.NONE
        self.joint = NO_JOINT
        self.last_reading = reading
        self.last_time = now
        self.over_since = [None, None, None]
        return True


@runtime_checkable
class FaultInjectable(Protocol):
    """Motors that can fake a fault for the test-only InjectMotorFault request
    (the simulator's; on a tile, a HAL test hook that falsifies only what the
    detection sees or holds a leg's setpoint — never moves a leg)."""

    def inject_motor_fault(self, joint: int, kind: MotorFaultKind) -> None:
        """Inject ``kind`` into leg ``joint`` (0..2); NONE clears the leg."""
        ...
