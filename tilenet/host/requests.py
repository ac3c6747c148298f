"""Requests to one tile as plain values, and the outcomes of running them.

moteus's rule: a command is built as a value (``make_position(...)``) and a
transport executes a batch of them per cycle. Here a :class:`TileRequest` is
the tile (row, col), the body to send and the reply type that answers it;
nothing is sent when it is made. :meth:`tilenet.host.ArrayClient.cycle` sends a
batch concurrently and gives back one :data:`Outcome` per tile; its single-tile
methods (``set_pose``, ``hold``, ...) run one request and raise on failure.

Outcomes (never raised by a cycle):

* the reply body (``expect``): PoseTaken, StateReport, Ack, ...;
* :class:`~firmware_proto.session.Nacked` — the tile refused (``code``, ``detail``);
* :class:`Timeout` — no usable answer: the session gave up after its retries
  (``error`` the :class:`~firmware_proto.session.ReplyTimeout`), the reply was of
  another type (``error`` the :class:`~firmware_proto.session.UnexpectedReply`),
  or the cycle's deadline passed first (``error`` None).

Units: poses (δ rad, φ rad, r mm) in the **array** frame; joint angles rad;
vibration mm and Hz; encoder zero in counts (0..16383).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, TypeAlias, TypeVar

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey
from firmware_proto.session import Nacked, ReplyTimeout, UnexpectedReply
from tilenet.aliases import Pose, TileIndex

__all__ = [
    "Outcome",
    "TileRequest",
    "Timeout",
    "calibration",
    "estop",
    "get_config",
    "hold",
    "identify",
    "info",
    "neighbours",
    "ping",
    "reply_or_raise",
    "resume",
    "set_calibration",
    "set_config",
    "set_joint_angles",
    "set_pose",
    "stage_pose",
    "state",
    "stop",
    "vibrate",
]

R = TypeVar("R", bound=m.Body, covariant=True)
B = TypeVar("B", bound=m.Body)


@dataclass(frozen=True, slots=True)
class TileRequest(Generic[R]):
    """``body`` for ``tile`` (row, col), answered by a reply of type ``expect``.

    ``expect`` is :class:`~firmware_proto.messages.Ack` for commands without a
    typed reply: they are sent with ACK_REQUESTED.
    """

    tile: TileIndex
    body: m.Body
    expect: type[R]


@dataclass(frozen=True, slots=True)
class Timeout:
    """No usable answer from one tile; ``error`` says why (None: the cycle's deadline)."""

    error: ReplyTimeout | UnexpectedReply | None = None

    @property
    def deadline_passed(self) -> bool:
        """The cycle's deadline came before the session gave up (the tile may still answer)."""
        return self.error is None

    def __str__(self) -> str:
        return "the cycle's deadline passed first" if self.error is None else str(self.error)


#: What a cycle gives for one tile: the reply, a refusal, or no usable answer.
Outcome: TypeAlias = B | Nacked | Timeout


def reply_or_raise(outcome: Outcome[B]) -> B:
    """The reply of an outcome; raises the :class:`Nacked`, or the Timeout's error
    (:class:`TimeoutError` for a cycle's deadline)."""
    if isinstance(outcome, Nacked):
        raise outcome
    if isinstance(outcome, Timeout):
        if outcome.error is None:
            raise TimeoutError(str(outcome))
        raise outcome.error
    return outcome


# ---------------------------------------------------------------------- motion


def set_pose(tile: TileIndex, pose: Pose, *, saturate: bool = False) -> TileRequest[m.PoseTaken]:
    """Move to ``pose`` (δ rad in [−π, π], φ rad, r mm; array frame) now."""
    return TileRequest(tile, m.SetPose(*pose, saturate=saturate), m.PoseTaken)


def stage_pose(
    tile: TileIndex, pose: Pose, *, batch: int, saturate: bool = False
) -> TileRequest[m.PoseTaken]:
    """Stage a move to ``pose`` under ``batch`` (u16); a broadcast Commit starts it."""
    return TileRequest(tile, m.StagePose(*pose, saturate=saturate, batch=batch), m.PoseTaken)


def set_joint_angles(tile: TileIndex, theta: tuple[float, float, float]) -> TileRequest[m.Ack]:
    """Move to joint angles θ₁..θ₃ (rad); Nacked JOINT_LIMIT outside the tile's limits."""
    return TileRequest(tile, m.SetJointAngles(theta), m.Ack)


def hold(tile: TileIndex) -> TileRequest[m.Ack]:
    """Safe hold: hold the measured angles (not latched)."""
    return TileRequest(tile, m.Hold(), m.Ack)


def identify(tile: TileIndex, seconds: float) -> TileRequest[m.Ack]:
    """Blink the tile's indicator for ``seconds`` (0 stops it), so a person finds it."""
    return TileRequest(tile, m.Identify(seconds), m.Ack)


def stop(tile: TileIndex) -> TileRequest[m.Ack]:
    """Decelerate at acc_max and hold (not latched)."""
    return TileRequest(tile, m.Stop(), m.Ack)


def vibrate(tile: TileIndex, amplitude_mm: float, frequency_hz: float) -> TileRequest[m.Ack]:
    """r oscillation of ``amplitude_mm`` at ``frequency_hz``; amplitude 0 stops it."""
    return TileRequest(tile, m.Vibrate(amplitude_mm, frequency_hz), m.Ack)


def estop(tile: TileIndex) -> TileRequest[m.Ack]:
    """Emergency stop (latched until Resume)."""
    return TileRequest(tile, m.EmergencyStop(), m.Ack)


def resume(tile: TileIndex) -> TileRequest[m.Ack]:
    """Clear the emergency-stop and watchdog latches."""
    return TileRequest(tile, m.Resume(), m.Ack)


# ---------------------------------------------------------------------- queries


def ping(tile: TileIndex, nonce: int) -> TileRequest[m.Pong]:
    """Echo ``nonce`` (u32); only a Pong echoing it answers."""
    return TileRequest(tile, m.Ping(nonce), m.Pong)


def info(tile: TileIndex) -> TileRequest[m.Info]:
    """Firmware, protocol version and schema fingerprint."""
    return TileRequest(tile, m.GetInfo(), m.Info)


def state(tile: TileIndex) -> TileRequest[m.StateReport]:
    """StateReport: pose (array frame), joints rad, mode, faults, counters."""
    return TileRequest(tile, m.GetState(), m.StateReport)


def neighbours(tile: TileIndex) -> TileRequest[m.NeighbourReport]:
    """NeighbourReport: yaw, and per physical port link state and neighbour."""
    return TileRequest(tile, m.GetNeighbours(), m.NeighbourReport)


def get_config(tile: TileIndex, key: ConfigKey) -> TileRequest[m.ConfigValue]:
    """The value of one runtime variable (units in ``CONFIG_SPECS``)."""
    return TileRequest(tile, m.GetConfig(key), m.ConfigValue)


def set_config(tile: TileIndex, key: ConfigKey, value: float) -> TileRequest[m.ConfigValue]:
    """Set one runtime variable; the reply carries the value in force (Nack BAD_VALUE)."""
    return TileRequest(tile, m.SetConfig(key, value), m.ConfigValue)


def calibration(tile: TileIndex) -> TileRequest[m.Calibration]:
    """The stored encoder calibration."""
    return TileRequest(tile, m.GetCalibration(), m.Calibration)


def set_calibration(
    tile: TileIndex, zero: tuple[int, int, int], reversed_: tuple[bool, bool, bool]
) -> TileRequest[m.Ack]:
    """Store encoder zero counts (0..16383) and directions; the tile persists them."""
    return TileRequest(tile, m.SetCalibration(zero, reversed_), m.Ack)
