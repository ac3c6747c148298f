"""A virtual array: N×M tile agents wired by simulated cables, motors in one bank.

Owned by the virtual-array engineer (issue 4); the first minimal version came
from the tile-agent engineer and its API (``VirtualArray(rows, cols, config)``,
``host``, ``agents``/``agent()``/``tiles()``, ``drivers``, ``bus``, ``cut``,
``restore``, ``kill``, ``restart``) is kept.

:class:`VirtualArray` builds, for ``rows × cols`` tiles,

* one :class:`sim.bus.SimBus` with a UART cable between every pair of
  edge-adjacent tiles (array E of (r, c) ↔ array W of (r, c + 1), array S of
  (r, c) ↔ array N of (r + 1, c)), each plugged into the *physical* port that
  faces that way given the tile's mounting yaw
  (:func:`firmware_proto.addresses.port_of_direction`) — unless a
  :class:`Rewire` of the config plugs it somewhere else (a miswired array) —
  and one USB cable from the node ``"host"`` to the root tile (default (0, 0));
  the cabling lives in :mod:`sim.array_wiring`;
* one :class:`sim.motors.SimMotors` bank (:attr:`VirtualArray.motors`) of
  3 motors per present tile, each tile's :class:`sim.motors.SimMotorDriver` a
  slice of it (the bank integrates all legs in one vectorised step), started at
  the neutral pose's joint angles; the surface physics loads the legs through
  ``motors.external_torque`` and reads :meth:`VirtualArray.joint_angles` /
  :meth:`VirtualArray.poses` (arrays of shape (rows, cols, 3));
* one :class:`tilenet.agent.TileAgent` per present tile, run under the array's
  own ``asyncio.TaskGroup`` while the array is entered (``async with``), their
  setpoint loops ticked by one :class:`tilenet.agent.ticker.SharedTicker`
  (``config.shared_ticker``, default on; each agent's own timer otherwise).

Missing tiles (``config.missing``) have no agent; their cables exist but the
bus node is dead from the start (a neighbour's port is connected to silence).
Mounting yaws come from ``config.array.mounting_yaw``. Everything runs on the
event loop's clock: under ``looptime`` (:func:`sim.virtual_time.run_virtual`,
re-exported here) the array is
deterministic for a seed and runs faster than real time; on a normal loop it
runs in real time (the pty bridge, ``tilenet sim serve``).

The host's end of the USB cable is :attr:`VirtualArray.host`, a
:class:`firmware_proto.link.Link`. :func:`open_sim_array_link` is the hook of
the ``sim://ROWSxCOLS`` link scheme (:mod:`sim.link_scheme`): it starts an
array and returns a Link whose ``close()`` stops it.

Frames and units: joint angles rad (from the tile base plane); poses
(δ rad, φ rad, r mm) in the **array** frame unless a name says ``tile``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from firmware_proto.addresses import Port, port_of_direction
from firmware_proto.constants import DEFAULT_BAUD
from firmware_proto.enums import Capability, TileMode
from firmware_proto.link import Link, LinkClosed
from sim.array_wiring import (
    HOST_NODE,
    CableSpec,
    Rewire,
    cable_directions,
    swapped_ports,
    tile_node,
    wire_array,
)
from sim.bus import UART_LATENCY, USB_LATENCY, FaultModel, SimBus, SimLink
from sim.motors import MotorParams, RecordingDriver, SetpointRecord, SimMotorDriver, SimMotors
from sim.motors_faults import MotorFaultKind
from sim.virtual_time import run_virtual
from tilenet.agent import AgentConfig, AgentFaults, MemoryStore, TileAgent
from tilenet.agent.faults import NO_FAULTS
from tilenet.agent.ticker import SharedTicker
from tilenet.aliases import NEUTRAL_POSE, Pose, TileIndex
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles

__all__ = [
    "HOST_NODE",
    "RecordingDriver",
    "Rewire",
    "SimArrayLink",
    "VirtualArray",
    "VirtualArrayConfig",
    "open_sim_array_link",
    "run_virtual",
    "swapped_ports",
    "tile_node",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VirtualArrayConfig:
    """How the virtual array is built (geometry, agents, links, faults).

    ``array``: geometry (its rows/cols are replaced by the array's size; its
    ``mounting_yaw`` gives each tile's yaw). ``agent``: every agent's config.
    ``baud`` (bit/s), ``latency`` (s) of the UART cables; ``usb_latency`` (s).
    ``faults``: the fault model of every UART cable (``usb_faults`` for USB).
    ``tile_faults``: deliberate agent misbehaviours per tile (default
    ``all_faults``, itself default none). ``missing``: tiles left out.
    ``rewire``: wiring mistakes (:class:`Rewire`). ``root``: the tile the host's
    USB is plugged into. ``seed``: the bus fault seed. ``neutral``: start pose
    (δ rad, φ rad, r mm; tile frame = array frame at φ = 0). ``motor_params``:
    the motor model. ``motor_faults``: motor faults injected at construction,
    ``(tile, leg 0..2, kind)`` (:mod:`sim.motors_faults`; later ones with
    ``va.drivers[rc].inject_stall(leg)`` etc.). ``record_setpoints``: keep
    every setpoint each driver receives (:attr:`VirtualArray.setpoint_log`;
    costs memory, for tests).
    ``shared_ticker``: tick every agent's setpoint loop from one
    :class:`tilenet.agent.ticker.SharedTicker` (default on: one wake-up per
    period for the whole array instead of one timer per tile). The tiles tick
    in phase either way — they all boot at the same loop time — except a tile
    restarted with :meth:`VirtualArray.restart`, which joins the array's phase
    under the shared ticker and keeps its own boot phase without it. Hardware
    tiles run on independent phases; turn it off to model a restart's phase.
    ``quiescent``: under the shared ticker, a tile with nothing to do does not
    tick (:func:`tilenet.agent.setpoint_loop.quiet_until`: at rest, encoders
    unchanged; asleep until its next deadline, a received chunk, or its
    encoders reading differently — checked for the whole bank once per period,
    :meth:`VirtualArray.encoder_watch`). Default on: the run is the same, bit
    for bit, as with every tile ticking (``counters.ticks`` counts the ticks
    executed, and ``record_setpoints`` logs only those). Ignored without the
    shared ticker. ``change_chatter_above``: an array of more tiles than this
    whose ``agent`` config is the default runs every agent with
    :meth:`tilenet.agent.AgentConfig.change_driven` chatter (NeighbourPose on
    change plus a keep-alive: docs/large_arrays.md) — at the default periodic
    §9.4 chatter a 32×32 array in real time cannot keep up; None: never.
    """

    array: ArrayGeometry = field(default_factory=ArrayGeometry)
    agent: AgentConfig = field(default_factory=AgentConfig)
    baud: float = DEFAULT_BAUD
    latency: float = UART_LATENCY
    usb_latency: float = USB_LATENCY
    faults: FaultModel = field(default_factory=FaultModel)
    usb_faults: FaultModel = field(default_factory=FaultModel)
    tile_faults: Mapping[TileIndex, AgentFaults] = field(default_factory=dict)
    all_faults: AgentFaults = NO_FAULTS
    missing: frozenset[TileIndex] = frozenset()
    rewire: tuple[Rewire, ...] = ()
    root: TileIndex = (0, 0)
    seed: int = 0
    neutral: Pose = NEUTRAL_POSE
    motor_params: MotorParams | None = None
    motor_faults: tuple[tuple[TileIndex, int, MotorFaultKind], ...] = ()
    record_setpoints: bool = False
    shared_ticker: bool = True
    quiescent: bool = True
    change_chatter_above: int | None = 256


class VirtualArray:
    """``rows × cols`` tile agents on a simulated bus (see the module docstring).

    Use as ``async with VirtualArray(4, 4) as va: ... va.host ...``; leaving the
    block closes every agent (motors left in safe hold: energised, holding the
    last measured angles) and waits for them.
    """

    def __init__(self, rows: int, cols: int, config: VirtualArrayConfig | None = None) -> None:
        cfg = config or VirtualArrayConfig()
        if not (1 <= rows <= 64 and 1 <= cols <= 64):
            raise ValueError(f"array size must be 1..64 × 1..64, got {rows}×{cols}")
        if cfg.root in cfg.missing or not (0 <= cfg.root[0] < rows and 0 <= cfg.root[1] < cols):
            raise ValueError(f"root tile {cfg.root} must be a present tile of {rows}×{cols}")
        for rc in cfg.missing:
            if not (0 <= rc[0] < rows and 0 <= rc[1] < cols):
                raise ValueError(f"missing tile {rc} is not a tile of {rows}×{cols}")
        self.rows = rows
        self.cols = cols
        large = cfg.change_chatter_above is not None and rows * cols > cfg.change_chatter_above
        if large and cfg.agent == AgentConfig():
            cfg = dataclasses.replace(cfg, agent=AgentConfig.change_driven())
        self.config = cfg
        geom = cfg.array
        if (geom.rows, geom.cols) != (rows, cols):
            if geom.mounting_yaw is not None:
                raise ValueError(
                    f"array.mounting_yaw is {geom.rows}×{geom.cols}, the array is {rows}×{cols}"
                )
            geom = geom.model_copy(update={"rows": rows, "cols": cols})
        self.geometry = geom
        self.bus = SimBus(seed=cfg.seed)
        #: Present tiles, row-major.
        self.coords: list[TileIndex] = [
            (r, c) for r in range(rows) for c in range(cols) if (r, c) not in cfg.missing
        ]
        sol = joint_angles_from_pose(cfg.neutral[0], cfg.neutral[1], cfg.neutral[2], geom.tile)
        if not bool(sol.ok):
            raise ValueError(f"neutral pose {cfg.neutral} is not reachable")
        self._start_angles = np.tile(
            np.asarray(sol.theta, dtype=np.float64).reshape(3), len(self.coords)
        )
        self.motors = self._new_bank(_loop_time_or_zero())
        #: Bank slice index of each present tile (motors 3i..3i+2).
        self.index: dict[TileIndex, int] = {rc: i for i, rc in enumerate(self.coords)}
        self.drivers: dict[TileIndex, SimMotorDriver] = {}
        self.stores: dict[TileIndex, MemoryStore] = {}
        #: Every setpoint each tile's driver received (only with ``record_setpoints``).
        self.setpoint_log: dict[TileIndex, list[SetpointRecord]] = {}
        for i, rc in enumerate(self.coords):
            self.drivers[rc] = SimMotorDriver(self.motors, first=3 * i)
            self.stores[rc] = MemoryStore()
            if cfg.record_setpoints:
                self.setpoint_log[rc] = []
        self._inject_motor_faults(cfg.motor_faults)
        self._links = wire_array(
            self.bus, geom, CableSpec(cfg.baud, cfg.latency, cfg.faults), cfg.rewire
        )
        host_end, root_end = self.bus.usb(
            HOST_NODE, tile_node(*cfg.root), latency=cfg.usb_latency, faults=cfg.usb_faults
        )
        self._links[cfg.root][Port.USB] = root_end
        #: The host's end of the USB cable to the root tile.
        self.host: SimLink = host_end
        #: The shared setpoint ticker (``config.shared_ticker``), else None.
        self.ticker = (
            SharedTicker(
                1.0 / cfg.agent.setpoint_rate_hz,
                quiescent=cfg.quiescent,
                watch=self.encoder_watch if cfg.quiescent else None,
            )
            if cfg.shared_ticker
            else None
        )
        #: Ticker key (``id(agent)``) of each present tile, bank slice order.
        self._keys: list[int] = [0] * len(self.coords)
        #: The bank's encoder readings at the previous period (the watch compares).
        self._watched: FloatArray | None = None
        #: Ticker keys of tiles whose injected motor faults changed since the last watch.
        self._fault_woken: set[int] = set()
        # The simulated motors can fake faults: the agents say so (InjectMotorFault).
        caps = int(cfg.agent.capabilities | Capability.FAULT_INJECTION)
        self._agent_config = cfg.agent.model_copy(update={"capabilities": caps})
        self.agents: dict[TileIndex, TileAgent] = {}
        for rc in self.coords:
            self.agents[rc] = self._make_agent(rc, self._links[rc])
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: dict[TileIndex, asyncio.Task[None]] = {}
        self._started_once = False
        self._ticker_task: asyncio.Task[None] | None = None

    def _inject_motor_faults(
        self, faults: tuple[tuple[TileIndex, int, MotorFaultKind], ...]
    ) -> None:
        for rc, leg, kind in faults:
            if rc not in self.drivers:
                raise ValueError(
                    f"motor fault on tile {rc}: not a present tile of {self.rows}×{self.cols}"
                )
            self.drivers[rc].inject_motor_fault(leg, kind)

    def _new_bank(self, start_time: float) -> SimMotors:
        # The bank integrates from start_time: it must be the loop's clock at start,
        # or a real-time loop (clock = seconds since boot) would integrate hours.
        return SimMotors(
            3 * len(self.coords),
            self.config.motor_params,
            start_time=start_time,
            start_angles=self._start_angles,
        )

    def _make_agent(self, rc: TileIndex, links: Mapping[Port, Link | None]) -> TileAgent:
        cfg = self.config
        r, c = rc
        driver: Any = self.drivers[rc]
        if cfg.record_setpoints:
            driver = RecordingDriver(self.drivers[rc], self.setpoint_log[rc])
        agent = TileAgent(
            links,
            driver,
            array=self.geometry,
            config=self._agent_config,
            store=self.stores[rc],
            unique_id=b"sim" + bytes([r, c]),
            faults=cfg.tile_faults.get(rc, cfg.all_faults),
            name=tile_node(r, c),
            ticker=self.ticker,
        )
        self._keys[self.index[rc]] = id(agent)
        key = id(agent)
        self.drivers[rc].injected.on_change = lambda: self._fault_woken.add(key)
        return agent

    def encoder_watch(self, now: float) -> list[int]:
        """Ticker keys of the tiles whose encoders read differently at ``now`` (s)
        than at the previous call: the quiescent ticker wakes them (one vectorised
        comparison of the whole bank per period, instead of a tick per tile)."""
        joints = self.motors.measured_joints(now)
        before, self._watched = self._watched, joints
        woken, self._fault_woken = self._fault_woken, set()
        ticker = self.ticker
        if ticker is None or not ticker.sleeping:
            return []
        keys = self._keys
        changed: list[int] = []
        # The same array: the bank proved nothing moved (its rest skip-ahead).
        if before is not None and before is not joints and before.shape == joints.shape:
            moved = np.flatnonzero((joints != before).reshape(-1, 3).any(axis=1))
            changed = [keys[i] for i in moved.tolist()]
        # Injected faults wake their tile whether or not any encoder moved.
        return changed + sorted(woken.difference(changed))

    # ------------------------------------------------------------------ lifecycle

    @property
    def running(self) -> bool:
        """True while the array is entered."""
        return self._tg is not None

    async def __aenter__(self) -> VirtualArray:
        now = asyncio.get_running_loop().time()
        if abs(self.motors.time - now) > 1.0 and not self._started_once:
            # Built outside this loop's time base: restart the (untouched) bank at now.
            torque = self.motors.external_torque
            self.motors = self._new_bank(now)
            self.motors.external_torque = torque
            for drv in self.drivers.values():
                drv.bank = self.motors
        self._started_once = True
        tg = asyncio.TaskGroup()
        await tg.__aenter__()
        self._tg = tg
        for rc in self.config.missing:
            self.bus.kill(tile_node(*rc))
        if self.ticker is not None:
            self._ticker_task = tg.create_task(self.ticker.run(), name="shared ticker")
        for rc, agent in self.agents.items():
            self._tasks[rc] = tg.create_task(agent.run(), name=agent.name)
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for agent in self.agents.values():
            agent.close()
        if self._ticker_task is not None:
            self._ticker_task.cancel()
            self._ticker_task = None
        tg, self._tg = self._tg, None
        if tg is not None:
            await tg.__aexit__(exc_type, exc, tb)

    # ------------------------------------------------------------------ access

    def agent(self, row: int, col: int) -> TileAgent:
        """The agent of tile (row, col) (KeyError for a missing tile)."""
        return self.agents[(row, col)]

    def tiles(self) -> Iterable[tuple[TileIndex, TileAgent]]:
        """(coordinate, agent) of every present tile, row-major."""
        return self.agents.items()

    @property
    def now(self) -> float:
        """The running loop's time, s."""
        return asyncio.get_running_loop().time()

    def joint_angles(self, *, measured: bool = False) -> FloatArray:
        """Every tile's joint angles, shape (rows, cols, 3), rad; NaN for missing tiles.

        ``measured=False``: the true (unquantised) leg angles of the motor model
        (for physics); ``True``: what each tile's encoders read, through its
        calibration (what the tile itself believes).
        """
        now = self.now
        self.motors.advance(now)
        out = np.full((self.rows, self.cols, 3), np.nan)
        if measured:
            for rc, drv in self.drivers.items():
                out[rc] = drv.read_angles(now)
        else:
            q = self.motors.q.reshape(-1, 3)
            for rc, i in self.index.items():
                out[rc] = q[i]
        return out

    def poses(self, *, measured: bool = False) -> FloatArray:
        """Every tile's plate pose by forward kinematics, shape (rows, cols, 3).

        (δ rad in [−π, π), φ rad, r mm) in the **array** frame (δ_tile + mounting
        yaw); NaN for missing tiles. ``measured`` as in :meth:`joint_angles`.
        """
        theta = self.joint_angles(measured=measured)
        present = ~np.isnan(theta[..., 0])
        out = np.full_like(theta, np.nan)
        if not present.any():
            return out
        d, p, r = pose_from_joint_angles(theta[present], self.geometry.tile)
        yaw = np.array(
            [[self.geometry.yaw(row, col) for col in range(self.cols)] for row in range(self.rows)]
        )[present]
        out[present, 0] = (np.asarray(d) + yaw + math.pi) % (2 * math.pi) - math.pi
        out[present, 1] = p
        out[present, 2] = r
        return out

    def in_safe_hold(self) -> dict[TileIndex, bool]:
        """Per present tile: motors energised and the agent reports SAFE_HOLD or ESTOP."""
        return {
            rc: self.drivers[rc].energised and a.mode in (TileMode.SAFE_HOLD, TileMode.ESTOP)
            for rc, a in self.agents.items()
        }

    def expected_port(self, rc: TileIndex, direction: Port) -> Port:
        """Physical port of tile ``rc`` that faces array ``direction`` (given its yaw)."""
        return port_of_direction(direction, self.geometry.yaw_turns(*rc))

    def wiring(self, rc: TileIndex) -> dict[Port, Port | None]:
        """Physical port → array direction its cable actually runs in (None: no cable)."""
        return cable_directions(self.bus, rc)

    # ------------------------------------------------------------------ faults

    def cut(self, a: TileIndex, b: TileIndex) -> None:
        """Cut the cable between tiles ``a`` and ``b`` (neither end notices at once)."""
        self.bus.cut(tile_node(*a), tile_node(*b))

    def restore(self, a: TileIndex, b: TileIndex) -> None:
        """Reconnect the cable between tiles ``a`` and ``b``."""
        self.bus.restore(tile_node(*a), tile_node(*b))

    def kill(self, rc: TileIndex) -> None:
        """Power tile ``rc`` off: its agent stops (motors held), its links go dead."""
        self.bus.kill(tile_node(*rc))
        self.agents[rc].close()

    def restart(self, rc: TileIndex) -> None:
        """Power tile ``rc`` back on: a fresh agent (same store, so calibration persists)."""
        if self._tg is None:
            raise RuntimeError("restart() needs the array to be running (inside async with)")
        self.bus.restart(tile_node(*rc))
        agent = self._make_agent(rc, self._links[rc])
        self.agents[rc] = agent
        self._tasks[rc] = self._tg.create_task(agent.run(), name=agent.name)


def _loop_time_or_zero() -> float:
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return 0.0


# ---------------------------------------------------------------------- sim:// hook


class SimArrayLink(Link):
    """The host's USB Link to a running :class:`VirtualArray`; ``close()`` stops the array.

    The array runs in one supervisor task created on open and owned by this
    link (a Link factory returns an object, not a context, so the link is the
    owner): it enters the array's TaskGroup and waits for :meth:`close`, which
    then waits for every agent to end in safe hold. A failure of the array is
    re-raised by :meth:`close`.
    """

    def __init__(self, array: VirtualArray, url: str) -> None:
        self.array = array
        self.url = url
        self.max_frame = array.host.max_frame
        self._inner = array.host
        self._stop = asyncio.Event()
        self._started = asyncio.Event()
        self._closed = False
        self._runner: asyncio.Task[None] | None = None

    async def _start(self) -> None:
        self._runner = asyncio.get_running_loop().create_task(
            self._serve(), name=f"virtual array {self.url}"
        )
        await self._started.wait()

    async def _serve(self) -> None:
        try:
            async with self.array:
                self._started.set()
                await self._stop.wait()
        finally:
            self._started.set()

    @property
    def is_open(self) -> bool:
        return not self._closed and self._inner.is_open

    async def send(self, frame: bytes) -> None:
        if self._closed:
            raise LinkClosed(self.url, "link was closed")
        await self._inner.send(frame)

    async def receive(self) -> bytes:
        if self._closed:
            raise LinkClosed(self.url, "link was closed")
        return await self._inner.receive()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        await self._inner.close()
        self._stop.set()
        runner, self._runner = self._runner, None
        if runner is not None:
            await runner


async def open_sim_array_link(spec: Any, **options: Any) -> Link:
    """The ``sim://`` hook: start a virtual array for ``spec`` and return the host's Link.

    ``spec`` is a :class:`sim.link_scheme.SimArraySpec` (size, seed, baud,
    latencies, fault model). ``options`` may give ``config``
    (:class:`VirtualArrayConfig`, the spec's link fields replace its own),
    ``root`` (row, col) and ``yaws`` ({(row, col): quarter turns}). The array
    runs on the caller's loop: virtual time under ``looptime``, real time
    otherwise. Closing the Link stops the array (motors in safe hold).
    """
    base: VirtualArrayConfig = options.pop("config", None) or VirtualArrayConfig()
    root = options.pop("root", None)
    yaws = options.pop("yaws", None)
    if options:
        raise TypeError(f"unknown sim:// option(s): {', '.join(sorted(options))}")
    geom = base.array
    if (geom.rows, geom.cols) != (spec.rows, spec.cols):
        geom = geom.model_copy(update={"rows": spec.rows, "cols": spec.cols, "mounting_yaw": None})
    if yaws:
        geom = geom.with_yaws(yaws)
    if spec.strain_margin is not None:
        geom = geom.model_copy(update={"strain_margin": float(spec.strain_margin)})
    cfg = dataclasses.replace(
        base,
        array=geom,
        baud=float(spec.baud),
        latency=spec.latency,
        usb_latency=spec.usb_latency,
        faults=spec.faults,
        root=tuple(root) if root is not None else base.root,
        seed=spec.seed,
    )
    url = f"sim://{spec.rows}x{spec.cols}"
    link = SimArrayLink(VirtualArray(spec.rows, spec.cols, cfg), url)
    await link._start()
    return link
