"""Injected motor faults of one simulated tile: a failed encoder, a jammed leg.

:class:`InjectedFaults` is what a :class:`sim.motors.SimMotorDriver` consults to
falsify what it reports or to stop a leg following its commands, per leg (0..2):

* ``ENCODER_INVALID`` — the leg's reading is NaN, as a HAL reports an AS5048A
  error flag (magnetic field out of range, SPI parity error);
* ``ENCODER_JUMP`` — the reading is offset by a quarter turn (π/2, bit 12 of the
  14-bit count stuck) from the moment of injection on;
* ``STALL`` — the leg is jammed where it is at the next command: the driver
  commands the leg's measured shaft angle of that moment, whatever the tile
  asks, with zero feed-forward.

Only what the tile *sees* is falsified: the bank's angle loop keeps the true
shaft angle (on hardware SimpleFOC shares the sensor, and a failed encoder
would also upset the motor's own loop — which is why the tile must stop
commanding). Not modelled: the torque a jammed motor spends pushing against
the obstruction (the model holds the leg by commanding it, so its torque is a
holding torque, not the current limit).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from firmware_proto.enums import MotorFaultKind

__all__ = ["ENCODER_JUMP_RAD", "InjectedFaults", "MotorFaultKind", "parse_kind"]

FloatArray = NDArray[np.float64]
#: The offset of an ENCODER_JUMP, rad (4096 counts of 16384).
ENCODER_JUMP_RAD = math.pi / 2
_TWO_PI = 2 * math.pi

_NAMES = {
    "encoder": MotorFaultKind.ENCODER_INVALID,
    "encoder-invalid": MotorFaultKind.ENCODER_INVALID,
    "encoder-jump": MotorFaultKind.ENCODER_JUMP,
    "stall": MotorFaultKind.STALL,
}


def parse_kind(text: str) -> MotorFaultKind:
    """A fault kind from its name: ``encoder`` (= ``encoder-invalid``),
    ``encoder-jump`` or ``stall``; ValueError naming the choices otherwise."""
    kind = _NAMES.get(text.strip().lower())
    if kind is None:
        raise ValueError(f"fault kind: expected one of {', '.join(_NAMES)}, got {text!r}")
    return kind


def _check_joint(joint: int) -> int:
    if joint not in (0, 1, 2):
        raise ValueError(f"joint: expected 0, 1 or 2, got {joint!r}")
    return joint


class InjectedFaults:
    """The faults injected into one tile's three legs (none at first)."""

    __slots__ = ("encoder", "jam_raw", "on_change", "stalled")

    def __init__(self) -> None:
        #: Called after every inject/clear (the virtual array wakes a quiescent tile:
        #: on hardware the FOC loop reads the encoders whether or not the tile ticks).
        self.on_change: Callable[[], None] | None = None
        #: Leg → encoder fault kind (ENCODER_INVALID or ENCODER_JUMP).
        self.encoder: dict[int, MotorFaultKind] = {}
        #: Legs jammed; and the raw shaft angle (rad) each is held at, once known.
        self.stalled: set[int] = set()
        self.jam_raw: dict[int, float] = {}

    @property
    def any(self) -> bool:
        return bool(self.encoder or self.stalled)

    def inject(self, joint: int, kind: MotorFaultKind) -> None:
        """Inject ``kind`` into leg ``joint``; NONE clears the leg's faults."""
        j = _check_joint(joint)
        if kind is MotorFaultKind.NONE:
            self.clear(j)  # tells on_change itself
            return
        if kind is MotorFaultKind.STALL:
            self.stalled.add(j)
        else:
            self.encoder[j] = MotorFaultKind(kind)
        if self.on_change is not None:
            self.on_change()

    def clear(self, joint: int | None = None) -> None:
        """Clear the faults of leg ``joint`` (every leg when None)."""
        joints = (0, 1, 2) if joint is None else (_check_joint(joint),)
        for j in joints:
            self.encoder.pop(j, None)
            self.stalled.discard(j)
            self.jam_raw.pop(j, None)
        if self.on_change is not None:
            self.on_change()

    def falsify(self, angles: FloatArray, *, raw: bool) -> FloatArray:
        """The readings (3,) rad as the faulty encoders report them (a new array);
        ``raw`` angles are kept in [0, 2π), joint angles in [−π, π)."""
        out = np.array(angles, dtype=np.float64)
        for j, kind in self.encoder.items():
            if kind is MotorFaultKind.ENCODER_INVALID:
                out[j] = math.nan
            elif raw:
                out[j] = (out[j] + ENCODER_JUMP_RAD) % _TWO_PI
            else:
                out[j] = (out[j] + ENCODER_JUMP_RAD + math.pi) % _TWO_PI - math.pi
        out.setflags(write=False)
        return out
