"""Everything one tile knows, as plain data: the firmware's ``struct agent_state``.

:class:`AgentState` holds no I/O and no behaviour beyond a few derivations
(``mode``, ``latched``, ``coord``...) that read its own fields: the handlers
(:mod:`tilenet.agent.handlers`), the Motion service (:mod:`tilenet.agent.motion`),
port I/O (:mod:`tilenet.agent.network`) and the setpoint loop
(:mod:`tilenet.agent.setpoint_loop`) all read and write it. Groups of fields:

* configuration — construction-time ``config``, the array geometry, the
  runtime variables (GetConfig/SetConfig) and the tile geometry they imply;
* identity learned at enumeration — address, mounting yaw (and the
  port ↔ array-direction tables it implies), root, grid size;
* ports and routing — the five :class:`~tilenet.agent.ports.PortState`, the up
  links, the neighbours' link states, the route context, the broadcast
  de-duplication cache, the neighbour pose table, the outgoing sequence counter;
* latches and reports — heartbeat watchdog, motor fault watch, state stream pacer;
* motion — the setpoint generator (trajectory), last setpoint, measured
  angles, target and current pose, staged and pending moves, flags;
* counters.

Frames and units: poses (δ rad, φ rad, r mm) are array-frame; joint angles rad
(tile frame); times loop seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from firmware_proto.addresses import (
    HOST,
    UNASSIGNED,
    Port,
    direction_of_port,
    is_tile_address,
    port_of_direction,
    tile_coord,
)
from firmware_proto.dedup import DedupCache
from firmware_proto.enums import ConfigKey, TileMode
from firmware_proto.errors import ERROR_KINDS
from firmware_proto.routing import RouteContext
from tilenet.agent.config import AgentConfig
from tilenet.agent.motor_faults import MotorWatch
from tilenet.agent.neighbours import NeighbourTable
from tilenet.agent.ports import CARDINAL, PortState
from tilenet.agent.staging import PendingStart, Staged
from tilenet.agent.streaming import StreamPacer
from tilenet.agent.watchdog import HeartbeatWatchdog
from tilenet.aliases import Pose, TileIndex
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.setpoints import Mode, Setpoint, SetpointGenerator

__all__ = ["AgentCounters", "AgentState"]

_HALF_PI = math.pi / 2
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_ORIGIN: Pose = (0.0, 0.0, 0.0)


@dataclass(slots=True)
class AgentCounters:
    """Event counters of one agent (beyond the per-port decoder counters)."""

    executed: int = 0
    duplicates: int = 0
    refused: int = 0
    forwarded: int = 0
    route_drops: int = 0
    flood_duplicates: int = 0
    responses_ignored: int = 0
    handler_errors: int = 0
    ticks: int = 0
    bad_crc_accepted: int = 0


def _port_tables(yaw: int) -> tuple[tuple[Port, ...], tuple[Port, ...]]:
    # Indexed by Port value (USB = 4 maps to itself): no IntEnum built on the receive path.
    to_dir = (*(direction_of_port(p, yaw) for p in CARDINAL), Port.USB)
    to_port = (*(port_of_direction(d, yaw) for d in CARDINAL), Port.USB)
    return to_dir, to_port


@dataclass(slots=True, eq=False)
class AgentState:
    """One tile's state (see the module docstring). Build with :meth:`create`."""

    # -- configuration
    name: str
    config: AgentConfig
    array: ArrayGeometry
    unique_id: bytes
    ports: dict[Port, PortState]
    #: Tile geometry in force (θ and rate limits from the runtime variables).
    tile: TileGeometry
    #: Runtime variables (ConfigKey → value), set at boot.
    variables: dict[ConfigKey, float] = field(default_factory=dict)
    #: Setpoint period, s (1 / SETPOINT_RATE).
    period: float = 1.0 / 250.0
    # -- identity
    address: int = UNASSIGNED
    yaw_turns: int = 0
    #: Physical port (by value) → array direction; and the inverse.
    port_dir: tuple[Port, ...] = field(default_factory=lambda: _port_tables(0)[0])
    dir_port: tuple[Port, ...] = field(default_factory=lambda: _port_tables(0)[1])
    root: int | None = None
    #: Enumeration epoch of the assignment held (with ``root``), §7.4.4; None until assigned.
    epoch: int | None = None
    host_attached: bool = False
    grid_rows: int = 0
    grid_cols: int = 0
    # -- ports and routing
    links_up: frozenset[Port] = frozenset()  # array directions
    #: Up links of each neighbour (by array direction), from their LinkState.
    neighbour_links: dict[Port, frozenset[Port]] = field(default_factory=dict)
    route: RouteContext = field(
        default_factory=lambda: RouteContext(me=UNASSIGNED, links_up=frozenset())
    )
    seq: int = 0
    flood: DedupCache[None] = field(default_factory=DedupCache)
    neighbours: NeighbourTable = field(default_factory=lambda: NeighbourTable(2.0))
    next_housekeeping: float = 0.0
    next_link_state: float = 0.0
    #: The last NeighbourPose frame and what it said (reused while unchanged).
    announce_frame: bytes | None = None
    announce_key: tuple[Pose, Pose, int] | None = None
    #: Loop time housekeeping last sent NeighbourPose (chatter=change keep-alive).
    announced_at: float = -math.inf
    # -- latches and reports
    watchdog: HeartbeatWatchdog = field(default_factory=lambda: HeartbeatWatchdog(0.5))
    stream: StreamPacer = field(default_factory=StreamPacer)
    #: Motor fault detection (encoder, stall) and its latch.
    motor: MotorWatch = field(default_factory=MotorWatch)
    #: Where the state stream goes (the StreamState sender).
    stream_dst: int = HOST
    # -- motion
    generator: SetpointGenerator | None = None
    setpoint: Setpoint | None = None
    measured: np.ndarray = field(default_factory=lambda: _ZERO3)
    target_pose: Pose = _ORIGIN
    current_pose: Pose = _ORIGIN
    #: The measured angles (and yaw) current_pose was computed from.
    current_pose_key: tuple[float, float, float, int] | None = None
    saturated: bool = False
    safe_hold: bool = False
    calibrated: bool = False
    calibration_persisted: bool = False
    staged: Staged | None = None
    pending: PendingStart | None = None
    #: Loop time of the tick at which the last committed move started.
    last_commit_tick: float | None = None
    #: Requested start time of the last committed move, loop s.
    last_commit_start: float | None = None
    #: Loop time the last accepted Commit was received.
    last_commit_rx: float | None = None
    counters: AgentCounters = field(default_factory=AgentCounters)
    # -- indicator
    #: Loop time, s, until which the status LED blinks for Identify (−inf: not blinking).
    identify_until: float = -math.inf

    def identifying(self, now: float) -> bool:
        """The indicator is blinking for an Identify at loop time ``now`` (s)."""
        return now < self.identify_until

    @classmethod
    def create(
        cls,
        name: str,
        config: AgentConfig,
        array: ArrayGeometry,
        unique_id: bytes,
        ports: dict[Port, PortState],
    ) -> AgentState:
        """A tile's state before boot: unassigned, yaw 0, caches sized by ``config``."""
        return cls(
            name=name,
            config=config,
            array=array,
            unique_id=unique_id,
            ports=ports,
            tile=array.tile,
            period=1.0 / config.setpoint_rate_hz,
            flood=DedupCache(config.dedup_entries),
            neighbours=NeighbourTable(stale_after=config.link_timeout),
            watchdog=HeartbeatWatchdog(config.heartbeat_timeout),
        )

    # ------------------------------------------------------------------ derived

    @property
    def enumerated(self) -> bool:
        return is_tile_address(self.address)

    @property
    def coord(self) -> TileIndex | None:
        """(row, col) learned at enumeration, or None."""
        return tile_coord(self.address) if is_tile_address(self.address) else None

    @property
    def yaw(self) -> float:
        """Mounting yaw, rad (counter-clockwise)."""
        return self.yaw_turns * _HALF_PI

    @property
    def latched(self) -> bool:
        """Emergency-stop, watchdog or motor-fault latch set (motion requests are refused)."""
        gen = self.generator
        return self.watchdog.latched or bool(self.motor.fault) or (gen is not None and gen.estopped)

    @property
    def mode(self) -> TileMode:
        gen = self.generator
        if gen is not None and gen.estopped:
            return TileMode.ESTOP
        if self.watchdog.latched or self.safe_hold or self.motor.fault:
            return TileMode.SAFE_HOLD
        if gen is not None and gen.mode is Mode.VIBRATE:
            return TileMode.VIBRATING
        sp = self.setpoint
        if sp is not None and sp.moving:
            return TileMode.MOVING
        return TileMode.IDLE

    @property
    def moving(self) -> bool:
        """The last setpoint was part of a move."""
        sp = self.setpoint
        return sp is not None and sp.moving

    def decode_error_counts(self) -> tuple[int, ...]:
        """Decoder error counters summed over every port, ERROR_KINDS order."""
        totals = [0] * len(ERROR_KINDS)
        for ps in self.ports.values():
            for i, n in enumerate(ps.decoder.error_counts()):
                totals[i] += n
        return tuple(totals)

    # ------------------------------------------------------------------ updates

    def set_yaw(self, yaw: int) -> None:
        """Set the mounting yaw (quarter turns) and the port tables it implies."""
        self.yaw_turns = yaw
        self.port_dir, self.dir_port = _port_tables(yaw)

    def next_seq(self) -> int:
        """The next outgoing sequence number (u16, wraps)."""
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    def apply_variables(self) -> None:
        """Derive the tile geometry (θ, velocity, acceleration limits) and the strain
        margin in force from the runtime variables."""
        v = self.variables
        self.tile = self.array.tile.model_copy(
            update={
                "theta_min": v[ConfigKey.THETA_MIN],
                "theta_max": v[ConfigKey.THETA_MAX],
                "vel_max": v[ConfigKey.VEL_MAX],
                "acc_max": v[ConfigKey.ACC_MAX],
            }
        )
        if self.array.strain_margin != v[ConfigKey.STRAIN_MARGIN]:
            self.array = self.array.model_copy(update={"strain_margin": v[ConfigKey.STRAIN_MARGIN]})
