"""Calibration and configuration.

Classes that a request names as its reply come before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from firmware_proto.enums import ConfigKey
from firmware_proto.fields import F32, Bool, Enum
from firmware_proto.messages.body import REPLY, Body, register, request
from firmware_proto.messages.common import EncoderReversed, EncoderZero

__all__ = [
    "Calibration",
    "ConfigValue",
    "GetCalibration",
    "GetConfig",
    "SetCalibration",
    "SetConfig",
]


@register(0x24)
@dataclass(frozen=True, slots=True)
class SetCalibration(Body):
    """Store encoder zero and direction per leg; persisted. Reply: Ack."""

    CONTRACT = request()

    zero: EncoderZero
    reversed: EncoderReversed = (False, False, False)


@register(0x26)
@dataclass(frozen=True, slots=True)
class Calibration(Body):
    """The stored calibration (reply to GetCalibration)."""

    CONTRACT = REPLY

    zero: EncoderZero
    reversed: EncoderReversed
    persisted: Annotated[bool, Bool("stored in non-volatile memory")] = True


@register(0x25)
@dataclass(frozen=True, slots=True)
class GetCalibration(Body):
    """Request Calibration."""

    CONTRACT = request(Calibration, query=True)


@register(0x29)
@dataclass(frozen=True, slots=True)
class ConfigValue(Body):
    """The value of a configuration variable now in force."""

    CONTRACT = REPLY

    key: Annotated[ConfigKey, Enum(ConfigKey, "variable")]
    value: Annotated[float, F32(-1e9, 1e9, "per key", "value")]


@register(0x27)
@dataclass(frozen=True, slots=True)
class GetConfig(Body):
    """Request the value of one configuration variable. Reply: ConfigValue."""

    CONTRACT = request(ConfigValue, query=True)

    key: Annotated[ConfigKey, Enum(ConfigKey, "variable; units in CONFIG_SPECS")]


@register(0x28)
@dataclass(frozen=True, slots=True)
class SetConfig(Body):
    """Set one variable. Reply: ConfigValue (in force), or Nack BAD_VALUE (detail = key)."""

    CONTRACT = request(ConfigValue)

    key: Annotated[ConfigKey, Enum(ConfigKey, "variable; units and range in CONFIG_SPECS")]
    value: Annotated[float, F32(-1e9, 1e9, "per key", "new value")]
