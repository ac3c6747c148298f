"""Configuration of a tile agent: what a user (or the virtual array) sets up front.

Two layers:

* :class:`AgentConfig` (pydantic, frozen) — the agent's construction-time
  settings: loop rates, timeouts, queue sizes, identity. Rejected with a
  :class:`tilenet.geometry.ConfigError`-style message naming the field.
* the *runtime variables* of the wire protocol (``firmware_proto.enums.ConfigKey``,
  ranges in ``CONFIG_SPECS``): the values GetConfig/SetConfig read and write,
  persisted in the tile's store. :func:`initial_variables` derives their start
  values from the tile geometry (θ limits, vel/acc limits), the array's shared
  ``strain_margin`` and this config, then applies what the store holds.

Units: s, Hz, bit/s, µs, mm, rad as named in each field.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from firmware_proto.enums import CONFIG_SPECS, Capability, ConfigKey
from tilenet import __version__
from tilenet.geometry import ArrayGeometry

__all__ = ["DEFAULT_CAPABILITIES", "AgentConfig", "initial_variables"]

#: Everything this agent implements.
DEFAULT_CAPABILITIES = (
    Capability.LINK_DISABLE
    | Capability.VIBRATE
    | Capability.STREAM_STATE
    | Capability.PERSISTENT_CALIBRATION
    | Capability.STAGE_COMMIT
)


class AgentConfig(BaseModel):
    """Construction-time settings of one tile agent (defaults: the firmware's)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    setpoint_rate_hz: float = Field(250.0, ge=10.0, le=10_000.0, description="FOC loop rate, Hz")
    heartbeat_timeout: float = Field(
        0.5, ge=0.01, le=60.0, description="watchdog timeout once armed, s"
    )
    neighbour_period: float = Field(
        0.5, gt=0.0, le=10.0, description="NeighbourPose refresh on every link (also liveness), s"
    )
    linkstate_period: float = Field(
        1.0, gt=0.0, le=10.0, description="LinkState refresh on every link (§9.4: ≤ 1 s), s"
    )
    link_timeout: float = Field(
        2.0, gt=0.0, le=60.0, description="a port is down after this long without a frame (§9.4), s"
    )
    chatter: Literal["periodic", "change"] = Field(
        "periodic",
        description="NeighbourPose every neighbour_period (periodic, §9.4) or only when the "
        "pose changes plus a keep-alive (change, docs/large_arrays.md)",
    )
    keepalive_period: float = Field(
        2.0, gt=0.0, le=60.0, description="chatter=change: NeighbourPose at least this often, s"
    )
    link_baud: float = Field(1e6, ge=9600, le=12e6, description="UART baud of cardinal links")
    hop_latency_us: float = Field(
        20.0, ge=0.0, le=10_000.0, description="per-hop processing latency for Commit, µs"
    )
    link_retry: float = Field(
        0.1, gt=0.0, le=10.0, description="retry period of a broken link's reader, s"
    )
    dedup_entries: int = Field(
        256, ge=8, le=65536, description="(src, seq) entries remembered for duplicates"
    )
    tx_queue_frames: int = Field(64, ge=1, le=4096, description="frames queued per port")
    stream_share: float = Field(
        0.5, gt=0.0, le=1.0, description="fraction of a link a state stream may use"
    )
    firmware: str = Field(f"tilenet-agent {__version__}", max_length=24)
    capabilities: int = Field(int(DEFAULT_CAPABILITIES), ge=0, le=0xFFFFFFFF)

    @model_validator(mode="after")
    def _timeout_covers_period(self) -> AgentConfig:
        if self.link_timeout <= self.neighbour_period:
            raise ValueError(
                f"link_timeout must exceed neighbour_period ({self.neighbour_period} s) so a "
                f"live link is never declared down, got {self.link_timeout} s"
            )
        if self.chatter == "change" and (
            self.link_timeout <= self.keepalive_period + self.neighbour_period
        ):
            raise ValueError(
                f"chatter=change: link_timeout must exceed keepalive_period + neighbour_period "
                f"({self.keepalive_period + self.neighbour_period} s) so an idle live link is "
                f"never declared down, got {self.link_timeout} s"
            )
        return self

    @classmethod
    def change_driven(cls, keepalive_period: float = 2.0, **fields: Any) -> AgentConfig:
        """Change-driven chatter (docs/large_arrays.md): NeighbourPose on change plus a
        keep-alive every ``keepalive_period`` s, LinkState refreshed every 10 s, a link
        declared down after 2·keepalive_period + 1 s of silence."""
        base: dict[str, Any] = {
            "chatter": "change",
            "keepalive_period": keepalive_period,
            "linkstate_period": 10.0,
            "link_timeout": 2 * keepalive_period + 1.0,
        }
        return cls(**{**base, **fields})

    @property
    def capability_flags(self) -> Capability:
        return Capability(self.capabilities)


def initial_variables(
    array: ArrayGeometry, config: AgentConfig, stored: Mapping[str, Any] | None = None
) -> dict[ConfigKey, float]:
    """Start values of every ConfigKey: defaults ← geometry/config ← ``stored``.

    ``stored`` maps ConfigKey names (``"THETA_MAX"``) to values as persisted;
    unknown names and out-of-range values are ignored (a stale store never
    stops a tile from booting; its previous value or the default stays).
    """
    tile = array.tile
    values = {key: spec.default for key, spec in CONFIG_SPECS.items()}
    values[ConfigKey.THETA_MIN] = tile.theta_min
    values[ConfigKey.THETA_MAX] = tile.theta_max
    values[ConfigKey.VEL_MAX] = tile.vel_max
    values[ConfigKey.ACC_MAX] = tile.acc_max
    values[ConfigKey.STRAIN_MARGIN] = array.strain_margin
    values[ConfigKey.HEARTBEAT_TIMEOUT] = config.heartbeat_timeout
    values[ConfigKey.SETPOINT_RATE] = config.setpoint_rate_hz
    values[ConfigKey.LINK_BAUD] = config.link_baud
    values[ConfigKey.HOP_LATENCY] = config.hop_latency_us
    for name, value in (stored or {}).items():
        try:
            key = ConfigKey[name]
        except KeyError:
            continue
        spec = CONFIG_SPECS[key]
        if isinstance(value, int | float) and spec.lo <= float(value) <= spec.hi:
            values[key] = float(value)
    if values[ConfigKey.THETA_MIN] >= values[ConfigKey.THETA_MAX]:
        values[ConfigKey.THETA_MIN] = tile.theta_min
        values[ConfigKey.THETA_MAX] = tile.theta_max
    return values
