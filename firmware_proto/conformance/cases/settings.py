"""Configuration ranges (§10: out of range → Nack BAD_VALUE, nothing changed) and the
calibration store/restore round trip (§10)."""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_nack
from firmware_proto.enums import CONFIG_SPECS, Capability, ConfigKey, NackCode
from firmware_proto.messages import ENCODER_COUNTS


def _outside(key: ConfigKey) -> tuple[float, float]:
    """A value just below and one just above ``key``'s range (1 % of the bound, ≥ 1e-3),
    both still well-formed float32 on the wire (inside SetConfig's ±1e9)."""
    spec = CONFIG_SPECS[key]
    return spec.lo - max(abs(spec.lo) * 0.01, 1e-3), spec.hi + max(abs(spec.hi) * 0.01, 1e-3)


async def _value(ep: Endpoint, tile: int, key: ConfigKey) -> float:
    reply = await ep.session.call(m.GetConfig(key), dst=tile, expect=m.ConfigValue)
    return reply.value


@case(
    "config.ranges",
    clause=clause("config.ranges"),
    title="SetConfig outside a key's range → Nack BAD_VALUE (detail = key); the value stays",
    budget_s=20.0,
)
async def ranges(ep: Endpoint) -> None:
    rule = clause("config.ranges")
    tile = ep.root
    for key in ConfigKey:
        before = await _value(ep, tile, key)
        for value in _outside(key):
            nack = await expect_nack(
                ep,
                tile,
                m.SetConfig(key, value),
                NackCode.BAD_VALUE,
                rule,
                what=f"reply to SetConfig({key.name}, {value:g})",
            )
            require(
                nack.detail == int(key),
                rule,
                f"Nack.detail of SetConfig({key.name}, {value:g})",
                expected=int(key),
                got=nack.detail,
            )
        after = await _value(ep, tile, key)
        require(
            after == before,
            rule,
            f"{key.name} after the refused SetConfigs",
            expected=before,
            got=after,
        )


@case(
    "calibration.store",
    clause=clause("calibration"),
    title="SetCalibration is stored: GetCalibration returns it (persisted per capability)",
    budget_s=20.0,
)
async def store(ep: Endpoint) -> None:
    rule = clause("calibration")
    tile = ep.root
    await ep.settle(tile)
    original = await ep.session.call(m.GetCalibration(), dst=tile, expect=m.Calibration)
    # One count off on every leg (2π/16384 rad): a change any store shows, no real motion.
    zero = tuple((z + 1) % ENCODER_COUNTS for z in original.zero)
    flipped = tuple(original.reversed)
    ep.touched(tile)
    try:
        await ep.command(tile, m.SetCalibration(zero, flipped))
        got = await ep.session.call(m.GetCalibration(), dst=tile, expect=m.Calibration)
        require(
            (tuple(got.zero), tuple(got.reversed)) == (zero, flipped),
            rule,
            "GetCalibration after SetCalibration",
            expected=(zero, flipped),
            got=(tuple(got.zero), tuple(got.reversed)),
        )
        persistent = ep.has_capability(tile, Capability.PERSISTENT_CALIBRATION)
        require(
            got.persisted or not persistent,
            rule,
            "Calibration.persisted with Capability.PERSISTENT_CALIBRATION",
            expected=True,
            got=got.persisted,
        )
    finally:
        await ep.command(tile, m.SetCalibration(tuple(original.zero), tuple(original.reversed)))
    back = await ep.session.call(m.GetCalibration(), dst=tile, expect=m.Calibration)
    require(
        tuple(back.zero) == tuple(original.zero),
        rule,
        "GetCalibration after restoring the original",
        expected=tuple(original.zero),
        got=tuple(back.zero),
    )
