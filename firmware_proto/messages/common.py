"""Field types several message families share, declared once (array frame, mm and rad).

A pose is (δ, φ, r) with the end-effector centre O_E at t = r·n,
n = (sin φ cos δ, sin φ sin δ, cos φ); δ from +x counter-clockwise, φ the polar
angle of O_E (the plate itself tilts by 2φ under the mirror model). Wire ranges
are deliberately wider than the workspace: a tile answers an unreachable but
well-formed value with a Nack code (UNREACHABLE_POSE, JOINT_LIMIT, ...), not BAD_BODY.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

from firmware_proto.addresses import MAX_COORD
from firmware_proto.fields import F32, Bool, Boolx, UInt, UIntx
from firmware_proto.messages.body import Body

__all__ = [
    "ENCODER_COUNTS",
    "NEUTRAL_POSE",
    "PI",
    "Delta",
    "EncoderReversed",
    "EncoderZero",
    "Epoch",
    "GridCols",
    "GridRows",
    "Phi",
    "PoseBody",
    "Radius",
    "RequestHops",
    "Saturate",
]

PI = math.pi
#: The neutral pose (δ rad, φ rad, r mm) every tile starts from and returns to: flat,
#: 90 mm up, the same in every frame since φ = 0 (docs/protocol.md §6, §8).
NEUTRAL_POSE: tuple[float, float, float] = (0.0, 0.0, 90.0)
#: Encoder counts per revolution (AS5048A, 14 bit).
ENCODER_COUNTS = 1 << 14

Delta = Annotated[float, F32(-PI, PI, "rad", "azimuth of O_E from array +x, counter-clockwise")]
Phi = Annotated[float, F32(0.0, PI / 2, "rad", "polar angle of O_E from the tile z axis")]
Radius = Annotated[float, F32(0.0, 500.0, "mm", "distance from the base centre O_B to O_E")]
Saturate = Annotated[bool, Bool("saturate instead of rejecting")]
RequestHops = Annotated[int, UInt(0, 255, "links", "hops the request had travelled on arrival")]
GridRows = Annotated[int, UInt(0, MAX_COORD + 1, "", "grid rows, 0 = unknown")]
GridCols = Annotated[int, UInt(0, MAX_COORD + 1, "", "grid columns, 0 = unknown")]
#: Enumeration epoch: the host picks a fresh one per Enumerate; a tile re-identifies
#: when an Assign's (root, epoch) differs from the pair it holds (docs/protocol.md §7.4).
Epoch = Annotated[int, UInt(0, 0xFFFFFFFF, "", "enumeration epoch, fresh per Enumerate")]
EncoderZero = Annotated[
    tuple[int, ...],
    UIntx(3, 0, ENCODER_COUNTS - 1, "counts", "encoder reading at θ = 0, legs 1..3"),
]
EncoderReversed = Annotated[tuple[bool, ...], Boolx(3, "encoder counts down as θ grows, legs 1..3")]


@dataclass(frozen=True, slots=True)
class PoseBody(Body):
    """Base of the bodies that begin with a pose (δ, φ, r), array frame, rad and mm."""

    delta: Delta
    phi: Phi
    r: Radius
