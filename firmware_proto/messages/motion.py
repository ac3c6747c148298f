"""Motion: poses, joint angles, stage and commit, stops, latches, heartbeat.

Classes that a request names as its reply come before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from firmware_proto.fields import F32, Bool, F32x3, UInt
from firmware_proto.messages.body import REPLY, Body, register, request
from firmware_proto.messages.common import PI, PoseBody, RequestHops, Saturate

__all__ = [
    "Commit",
    "EmergencyStop",
    "Heartbeat",
    "Hold",
    "PoseTaken",
    "Resume",
    "SetJointAngles",
    "SetPose",
    "StagePose",
    "Stop",
    "Vibrate",
]


@register(0x11)
@dataclass(frozen=True, slots=True)
class PoseTaken(PoseBody):
    """Reply to SetPose/StagePose: the pose the tile moves to (array frame)."""

    CONTRACT = REPLY

    saturated: Annotated[bool, Bool("true if φ was reduced")] = False
    request_hops: RequestHops = 0


@register(0x10)
@dataclass(frozen=True, slots=True)
class SetPose(PoseBody):
    """Move to pose (δ, φ, r), array frame. Reply: PoseTaken, or Nack.

    ``saturate`` false: an unreachable pose is nacked UNREACHABLE_POSE and
    nothing moves. True: the tile keeps δ and r and reduces φ to the workspace
    boundary; PoseTaken reports the pose actually taken.
    """

    CONTRACT = request(PoseTaken, motion=True)

    saturate: Saturate = False


@register(0x12)
@dataclass(frozen=True, slots=True)
class SetJointAngles(Body):
    """Move legs 1..3 to θ (rad). Outside [theta_min, theta_max] → Nack JOINT_LIMIT."""

    CONTRACT = request(motion=True)

    theta: Annotated[
        tuple[float, float, float], F32x3(-PI, PI, "rad", "leg angles from the tile XY plane")
    ]


@register(0x13)
@dataclass(frozen=True, slots=True)
class Hold(Body):
    """Enter safe hold: hold the last measured joint angles, motors energised."""

    CONTRACT = request(broadcast=True)


@register(0x14)
@dataclass(frozen=True, slots=True)
class Vibrate(Body):
    """Superimpose r(t) = r₀ + A·sin(2πft) on the current target; A = 0 stops it."""

    CONTRACT = request(motion=True)

    amplitude: Annotated[
        float, F32(0.0, 100.0, "mm", "A; the tile scales it down to stay within θ limits")
    ] = 10.0
    frequency: Annotated[float, F32(0.0, 100.0, "Hz", "f")] = 10.0


@register(0x15)
@dataclass(frozen=True, slots=True)
class StagePose(PoseBody):
    """Store a pose move (not started) under ``batch``. Reply: PoseTaken or Nack.

    Replaces any previously staged move. Started by a Commit of the same batch.
    """

    CONTRACT = request(PoseTaken, motion=True)

    saturate: Saturate = False
    batch: Annotated[int, UInt(0, 0xFFFF, "", "batch id a Commit must name")] = 0


@register(0x16)
@dataclass(frozen=True, slots=True)
class Commit(Body):
    """Start the staged move of ``batch``, usually broadcast.

    Received at local time t_rx with header hops h, the tile starts at
    t_rx + start_delay − h·T_hop (see :func:`firmware_proto.timing.commit_start_offset_us`).
    """

    CONTRACT = request(motion=True, broadcast=True)

    batch: Annotated[int, UInt(0, 0xFFFF, "", "batch id of the staged moves to start")]
    start_delay_us: Annotated[
        int, UInt(0, 10_000_000, "µs", "delay from the root's receipt to start")
    ]


@register(0x17)
@dataclass(frozen=True, slots=True)
class Stop(Body):
    """Decelerate at acc_max to rest and hold there (not latched)."""

    CONTRACT = request(broadcast=True)


@register(0x18)
@dataclass(frozen=True, slots=True)
class EmergencyStop(Body):
    """Decelerate at acc_max, then hold; latched (motion commands nacked LATCHED) until Resume."""

    CONTRACT = request(broadcast=True)


@register(0x19)
@dataclass(frozen=True, slots=True)
class Resume(Body):
    """Clear the emergency-stop and watchdog latches; the tile stays holding."""

    CONTRACT = request(broadcast=True)


@register(0x1A)
@dataclass(frozen=True, slots=True)
class Heartbeat(Body):
    """Host keep-alive (usually broadcast). The first one arms the watchdog."""

    CONTRACT = request(broadcast=True)
