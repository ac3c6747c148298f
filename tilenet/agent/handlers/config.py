"""Calibration and configuration requests: Set/GetCalibration and Get/SetConfig.

Handlers of :data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
Both persist through the tile's store; a store failure is logged and reported
(calibration: Nack BUSY detail 1 after applying it), never a crash.
"""

from __future__ import annotations

import numpy as np
import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import HOST
from firmware_proto.enums import CONFIG_SPECS, ConfigKey, NackCode
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.errors import Refused
from tilenet.agent.persistence import StoreError
from tilenet.agent.ports import PortState
from tilenet.agent.reports import start_stream
from tilenet.motor_driver import ENCODER_COUNTS_PER_REV, ENCODER_LSB, Calibration

__all__ = [
    "handle_get_calibration",
    "handle_get_config",
    "handle_set_calibration",
    "handle_set_config",
]

_log = structlog.get_logger("tilenet.agent")
_LIMITS = (ConfigKey.THETA_MIN, ConfigKey.THETA_MAX)
_RATES = (ConfigKey.VEL_MAX, ConfigKey.ACC_MAX, ConfigKey.STRAIN_MARGIN)


def handle_set_calibration(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.SetCalibration)
    st = ctx.st
    if st.moving:
        raise Refused(NackCode.BUSY, 0, "calibrate while holding still")
    cal = Calibration(
        zero_offset=tuple(z * ENCODER_LSB for z in b.zero),  # type: ignore[arg-type]
        direction=tuple(-1 if rev else 1 for rev in b.reversed),  # type: ignore[arg-type]
    )
    persisted = True
    try:
        ctx.store.save(
            "calibration", {"zero_offset": list(cal.zero_offset), "direction": list(cal.direction)}
        )
    except StoreError as exc:
        _log.error("calibration_not_persisted", tile=st.name, error=str(exc))
        persisted = False
    ctx.motion.driver.set_calibration(cal)
    st.calibrated = True
    st.calibration_persisted = persisted
    # The joint angles changed meaning: hold where the legs now read.
    ctx.motion.hold_here(now)
    if not persisted:
        raise Refused(NackCode.BUSY, 1, "calibration applied but not persisted")
    return None


def handle_get_calibration(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    cal = ctx.motion.driver.calibration
    zero = tuple(round(z / ENCODER_LSB) % ENCODER_COUNTS_PER_REV for z in cal.zero_offset)
    return m.Calibration(
        zero=zero,
        reversed=tuple(d < 0 for d in cal.direction),
        persisted=ctx.st.calibration_persisted,
    )


def handle_get_config(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.GetConfig)
    return m.ConfigValue(b.key, ctx.st.variables[b.key])


def _set_limit(ctx: AgentContext, key: ConfigKey, value: float, now: float) -> None:
    """θ_min or θ_max: only while still, never leaving the legs outside."""
    st = ctx.st
    v = st.variables
    lo = value if key is ConfigKey.THETA_MIN else v[ConfigKey.THETA_MIN]
    hi = value if key is ConfigKey.THETA_MAX else v[ConfigKey.THETA_MAX]
    if not lo < hi:
        raise Refused(NackCode.BAD_VALUE, int(key), "theta_min must stay below theta_max")
    if st.moving:
        raise Refused(NackCode.BUSY, int(key), "change limits while holding still")
    gen = st.generator
    assert gen is not None
    held = gen.last_theta
    if np.any(held < lo) or np.any(held > hi):
        raise Refused(NackCode.BAD_VALUE, int(key), "the legs are outside the new limits")
    v[key] = value
    st.apply_variables()
    ctx.motion.hold_measured(now)


def _set_rate(ctx: AgentContext, value: float, now: float) -> None:
    """SETPOINT_RATE: only while still; the setpoint clock moves to the new period."""
    st = ctx.st
    if st.moving:
        raise Refused(
            NackCode.BUSY, int(ConfigKey.SETPOINT_RATE), "change the rate while holding still"
        )
    st.variables[ConfigKey.SETPOINT_RATE] = value
    st.period = 1.0 / value
    ctx.motion.hold_measured(now)
    ctx.retime()


def _set_plain(ctx: AgentContext, key: ConfigKey, value: float, now: float) -> None:
    st = ctx.st
    v = st.variables
    v[key] = value
    if key in _RATES:
        st.apply_variables()
        gen = st.generator
        assert gen is not None
        gen.vel_max = v[ConfigKey.VEL_MAX]
        gen.acc_max = v[ConfigKey.ACC_MAX]
    elif key is ConfigKey.HEARTBEAT_TIMEOUT:
        st.watchdog.set_timeout(value, now)


def handle_set_config(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.SetConfig)
    key, value = b.key, b.value
    spec = CONFIG_SPECS[key]
    if not spec.lo <= value <= spec.hi:
        raise Refused(NackCode.BAD_VALUE, int(key), f"{key.name} outside [{spec.lo}, {spec.hi}]")
    st = ctx.st
    if key in _LIMITS:
        _set_limit(ctx, key, value, now)
    elif key is ConfigKey.SETPOINT_RATE:
        _set_rate(ctx, value, now)
    elif key is ConfigKey.STREAM_RATE:
        st.variables[key] = start_stream(ctx, value, HOST, now)
    else:
        _set_plain(ctx, key, value, now)
    persist = {k.name: val for k, val in st.variables.items() if k is not ConfigKey.STREAM_RATE}
    try:
        ctx.store.save("config", persist)
    except StoreError as exc:
        _log.error("config_not_persisted", tile=st.name, error=str(exc))
    return m.ConfigValue(key, st.variables[key])
