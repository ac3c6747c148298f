"""Enumerations carried in message bodies: nack codes, capabilities, modes, faults, config keys."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = [
    "CONFIG_SPECS",
    "Capability",
    "ConfigKey",
    "ConfigSpec",
    "Fault",
    "MotorFaultKind",
    "NackCode",
    "TileMode",
]


class NackCode(enum.IntEnum):
    """Why a request was refused (``#:`` text: meaning; detail). A nack never moves a motor."""

    UNREACHABLE_POSE = 1  #: outside the IK workspace, saturate false; detail impl.-defined
    JOINT_LIMIT = 2  #: θ outside [THETA_MIN, THETA_MAX]; detail = leg 1..3, 0 from IK
    STRAIN_LIMIT = 3  #: sheet stretched beyond the margin; detail = array direction 0..3
    VERSION_MISMATCH = 4  #: header version ≠ ours; detail = our PROTOCOL_VERSION
    UNKNOWN_TYPE = 5  #: type id not in our catalogue; detail = the type id
    BAD_BODY = 6  #: body does not decode to the type's fields; detail = 0
    LATCHED = 7  #: emergency stop, watchdog or motor-fault latch set (send Resume); detail = 0
    BUSY = 8  #: cannot accept now (calibrating, store busy); detail impl.-defined
    NO_ROUTE = 9  #: a forwarder has no usable port toward dst; detail = the frame's dst
    HOP_LIMIT = 10  #: hops reached hop_limit before dst; detail = the frame's dst
    NOT_CAPABLE = 11  #: needs a Capability bit this tile lacks; detail = that bit
    SCHEMA_MISMATCH = 12  #: per-type schema tag ≠ ours; detail = our catalogue fingerprint
    BAD_VALUE = 13  #: a config value outside its range; detail = the ConfigKey
    NOT_ENUMERATED = 14  #: the tile has no coordinate yet; detail = 0
    NO_STAGED_MOVE = 15  #: unicast Commit of a batch with nothing staged; detail = batch
    INTERNAL = 255  #: firmware fault; detail is implementation-defined


class Capability(enum.IntFlag):
    """Capability bits reported in Info."""

    NONE = 0
    LINK_DISABLE = 0x01  #: implements the test-only LinkDisable command
    VIBRATE = 0x02  #: implements Vibrate (without it: Nack NOT_CAPABLE)
    STREAM_STATE = 0x04  #: implements StreamState
    PERSISTENT_CALIBRATION = 0x08  #: SetCalibration survives a power cycle
    STAGE_COMMIT = 0x10  #: implements StagePose and Commit
    FAULT_INJECTION = 0x20  #: implements the test-only InjectMotorFault command


class MotorFaultKind(enum.IntEnum):
    """What the test-only InjectMotorFault makes one leg do (see docs/protocol.md)."""

    NONE = 0  #: clear every injected fault of the leg
    ENCODER_INVALID = 1  #: the leg's encoder reading becomes invalid (NaN: an error flag)
    ENCODER_JUMP = 2  #: the reading jumps by a quarter turn (π/2) and stays offset
    STALL = 3  #: the leg stops following its commands (jammed where it is)


class TileMode(enum.IntEnum):
    """Tile motion state reported in StateReport (see docs/protocol.md §States)."""

    IDLE = 0  #: energised, at its last target
    MOVING = 1  #: executing a move
    VIBRATING = 2  #: oscillating r about its target
    SAFE_HOLD = 3  #: holding the last measured joint angles (Hold, or watchdog latch)
    ESTOP = 4  #: decelerating at acc_max or holding after an emergency stop (latched)


class Fault(enum.IntFlag):
    """Fault and latch bits reported in StateReport.faults."""

    NONE = 0
    WATCHDOG_LATCHED = 0x01  #: heartbeat lost; safe hold until Resume
    ESTOP_LATCHED = 0x02  #: emergency stop; until Resume
    ENCODER = 0x04  #: an encoder reading invalid or a jump beyond the mechanism's speed
    MOTOR = 0x08  #: a driver fault or a stall (following error beyond a bound for a time)
    NOT_CALIBRATED = 0x10  #: no calibration stored
    NOT_ENUMERATED = 0x20  #: no coordinate assigned yet
    SATURATED = 0x40  #: the current target was saturated to the workspace


class ConfigKey(enum.IntEnum):
    """Configuration variables of a tile (values are float32; units in CONFIG_SPECS)."""

    THETA_MIN = 1
    THETA_MAX = 2
    VEL_MAX = 3
    ACC_MAX = 4
    STRAIN_MARGIN = 5
    HEARTBEAT_TIMEOUT = 6
    STREAM_RATE = 7
    SETPOINT_RATE = 8
    LINK_BAUD = 9
    HOP_LATENCY = 10
    VIBRATE_AMPLITUDE = 11
    VIBRATE_FREQUENCY = 12


@dataclass(frozen=True, slots=True)
class ConfigSpec:
    """Unit, allowed range and default of a configuration variable."""

    unit: str
    lo: float
    hi: float
    default: float
    doc: str


CONFIG_SPECS: dict[ConfigKey, ConfigSpec] = {
    ConfigKey.THETA_MIN: ConfigSpec("rad", 0.0, 7 * math.pi / 18, 0.0, "lower joint limit"),
    ConfigKey.THETA_MAX: ConfigSpec(
        "rad", 0.0, 7 * math.pi / 18, 7 * math.pi / 18, "upper joint limit"
    ),
    ConfigKey.VEL_MAX: ConfigSpec("rad/s", 0.01, 100.0, 20 * math.pi / 9, "joint speed limit"),
    ConfigKey.ACC_MAX: ConfigSpec(
        "rad/s²", 0.01, 1000.0, 5 * math.pi / 6, "joint acceleration limit (also e-stop decel)"
    ),
    ConfigKey.STRAIN_MARGIN: ConfigSpec(
        "fraction of L",
        0.0,
        1.0,
        0.45,  # = tilenet ArrayGeometry.strain_margin (saturated table, every orientation)
        "neighbour nacks if α > (1+margin)·L or β > (1+margin)·√2·L",
    ),
    ConfigKey.HEARTBEAT_TIMEOUT: ConfigSpec(
        "s", 0.01, 60.0, 0.5, "watchdog: safe hold if no heartbeat for this long (once armed)"
    ),
    ConfigKey.STREAM_RATE: ConfigSpec("Hz", 0.0, 1000.0, 0.0, "StateReport stream rate, 0 = off"),
    ConfigKey.SETPOINT_RATE: ConfigSpec("Hz", 10.0, 10000.0, 250.0, "FOC setpoint loop rate"),
    ConfigKey.LINK_BAUD: ConfigSpec("baud", 9600.0, 12e6, 1e6, "UART baud of the cardinal links"),
    ConfigKey.HOP_LATENCY: ConfigSpec(
        "µs", 0.0, 10000.0, 20.0, "per-hop processing latency used by Commit compensation"
    ),
    ConfigKey.VIBRATE_AMPLITUDE: ConfigSpec("mm", 0.0, 100.0, 10.0, "default vibrate amplitude"),
    ConfigKey.VIBRATE_FREQUENCY: ConfigSpec("Hz", 0.0, 100.0, 10.0, "default vibrate frequency"),
}
