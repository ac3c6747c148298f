"""Calibration and configuration requests: Set/GetCalibration and Get/SetConfig.

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import HOST
from firmware_proto.enums import CONFIG_SPECS, ConfigKey, NackCode
from firmware_proto.messages import Message
from tilenet.agent.dispatch import Refused
from tilenet.agent.persistence import StoreError
from tilenet.agent.ports import PortState
from tilenet.motor_driver import ENCODER_COUNTS_PER_REV, ENCODER_LSB, Calibration

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["ConfigHandlers"]

_log = structlog.get_logger("tilenet.agent")


class ConfigHandlers(_Base):
    """Calibration and configuration requests handlers of a tile agent."""

    # ------------------------------------------------------------------ calibration, config

    def on_set_calibration(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.SetCalibration)
        if self.setpoint is not None and self.setpoint.moving:
            raise Refused(NackCode.BUSY, 0, "calibrate while holding still")
        cal = Calibration(
            zero_offset=tuple(z * ENCODER_LSB for z in b.zero),  # type: ignore[arg-type]
            direction=tuple(-1 if rev else 1 for rev in b.reversed),  # type: ignore[arg-type]
        )
        persisted = True
        try:
            self.store.save(
                "calibration",
                {"zero_offset": list(cal.zero_offset), "direction": list(cal.direction)},
            )
        except StoreError as exc:
            _log.error("calibration_not_persisted", tile=self.name, error=str(exc))
            persisted = False
        self.driver.set_calibration(cal)
        self._calibrated = True
        self._calibration_persisted = persisted
        # The joint angles changed meaning: hold where the legs now read.
        self._hold_measured(now)
        self._target_pose = self._current_pose
        if not persisted:
            raise Refused(NackCode.BUSY, 1, "calibration applied but not persisted")
        return None

    def on_get_calibration(self, msg: Message, ps: PortState, now: float) -> m.Body:
        cal = self.driver.calibration
        zero = tuple(round(z / ENCODER_LSB) % ENCODER_COUNTS_PER_REV for z in cal.zero_offset)
        return m.Calibration(
            zero=zero,
            reversed=tuple(d < 0 for d in cal.direction),
            persisted=self._calibration_persisted,
        )

    def on_get_config(self, msg: Message, ps: PortState, now: float) -> m.Body:
        b = msg.body
        assert isinstance(b, m.GetConfig)
        return m.ConfigValue(b.key, self.variables[b.key])

    def on_set_config(self, msg: Message, ps: PortState, now: float) -> m.Body:
        b = msg.body
        assert isinstance(b, m.SetConfig)
        key, value = b.key, b.value
        spec = CONFIG_SPECS[key]
        if not spec.lo <= value <= spec.hi:
            raise Refused(
                NackCode.BAD_VALUE, int(key), f"{key.name} outside [{spec.lo}, {spec.hi}]"
            )
        gen = self.generator
        assert gen is not None
        moving = self.setpoint is not None and self.setpoint.moving
        v = self.variables
        if key in (ConfigKey.THETA_MIN, ConfigKey.THETA_MAX):
            lo = value if key is ConfigKey.THETA_MIN else v[ConfigKey.THETA_MIN]
            hi = value if key is ConfigKey.THETA_MAX else v[ConfigKey.THETA_MAX]
            if not lo < hi:
                raise Refused(NackCode.BAD_VALUE, int(key), "theta_min must stay below theta_max")
            if moving:
                raise Refused(NackCode.BUSY, int(key), "change limits while holding still")
            held = gen.last_theta
            if np.any(held < lo) or np.any(held > hi):
                raise Refused(NackCode.BAD_VALUE, int(key), "the legs are outside the new limits")
            v[key] = value
            self._apply_variables()
            self._hold_measured(now)
        elif key is ConfigKey.SETPOINT_RATE:
            if moving:
                raise Refused(NackCode.BUSY, int(key), "change the rate while holding still")
            v[key] = value
            self._period = 1.0 / value
            self._hold_measured(now)
            if self._running:
                self._schedule_ticks()
        elif key is ConfigKey.STREAM_RATE:
            v[key] = self._start_stream(value, HOST, now)
        else:
            v[key] = value
            if key in (ConfigKey.VEL_MAX, ConfigKey.ACC_MAX, ConfigKey.STRAIN_MARGIN):
                self._apply_variables()
                gen.vel_max = v[ConfigKey.VEL_MAX]
                gen.acc_max = v[ConfigKey.ACC_MAX]
            elif key is ConfigKey.HEARTBEAT_TIMEOUT:
                self.watchdog.set_timeout(value, now)
        persist = {k.name: val for k, val in v.items() if k is not ConfigKey.STREAM_RATE}
        try:
            self.store.save("config", persist)
        except StoreError as exc:
            _log.error("config_not_persisted", tile=self.name, error=str(exc))
        return m.ConfigValue(key, v[key])
