"""The tile agent: one asyncio agent per tile, behaving as the tile firmware must.

Theory of operation
-------------------
A :class:`TileAgent` owns five ports (N, E, S, W in its own frame, and USB; any
may be unconnected), a :class:`~tilenet.motor_driver.MotorDriver` and a
:class:`~tilenet.setpoints.SetpointGenerator`. :meth:`TileAgent.run` starts,
under one ``asyncio.TaskGroup``:

* a **reader** per connected port: bytes → the port's ``Decoder`` → each
  message or protocol error handled synchronously (:meth:`_on_message`,
  :meth:`_on_error`); nothing in there awaits, so a frame is routed and
  executed in one step, as firmware does in its UART interrupt/poll loop;
* a **writer** per connected port draining its transmit queue;
* the **setpoint loop**: every ``1/setpoint_rate`` s, scheduled by absolute
  deadlines ``t0 + k·period`` (no drift) — by the agent's own
  :class:`~tilenet.agent.ticker.DeadlineTimer` (a ``call_at`` chain cancelled
  when :meth:`run` ends) or, in a simulator, a shared
  :class:`~tilenet.agent.ticker.SharedTicker` — it ticks the generator, commands the
  driver, reads back the encoders, checks the heartbeat watchdog, starts a
  committed move when its time has come, sends a due state-stream frame and,
  every ``neighbour_period``, does the housekeeping (NeighbourPose on every
  link, link liveness).

Every received frame goes through one decision (``firmware_proto.route``) with
the tile's :class:`~firmware_proto.RouteContext`: broadcasts are de-duplicated
on (src, seq) *before* routing, then delivered and flooded; unicast frames for
another tile are forwarded with fail-over and never back out of the arrival
port; frames for this tile (or LOCAL) are executed through the request table
(:mod:`tilenet.agent.dispatch`; the handlers live in the
``tilenet.agent.handlers_*`` mixins). A retransmitted unicast command (same
type and body) is answered from the reply cache and not executed again.

Frames and units: poses on the wire are array-frame (δ, φ, r) in rad and mm;
the tile solves IK in its own frame, δ_tile = δ_array − yaw (mounting yaw in
quarter turns learned at enumeration). Joint angles rad. Time is only ever the
running loop's clock (``loop.time()``, seconds), so the agent is deterministic
under a virtual-time loop (looptime).

Safety: nothing here raises out of a handler (errors are counted and nacked);
a Nack never moves a motor; the generator's guard keeps every setpoint within
the θ limits; when :meth:`run` ends for any reason the motors are left in
*safe hold* — energised, holding the last measured joint angles.
"""

from __future__ import annotations

import asyncio
import math
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import (
    BROADCAST,
    HOST,
    LOCAL,
    UNASSIGNED,
    Port,
    direction_of_port,
    is_tile_address,
    port_of_direction,
    tile_coord,
)
from firmware_proto.cobs import cobs_decode, cobs_encode
from firmware_proto.codec import decode_frame, encode
from firmware_proto.dedup import DedupCache
from firmware_proto.enums import ConfigKey, Fault, NackCode, TileMode
from firmware_proto.errors import (
    ERROR_KINDS,
    CobsError,
    CrcError,
    FrameTooLong,
    HeaderError,
    ProtocolError,
)
from firmware_proto.header import Flags, Header
from firmware_proto.link import Link, LinkBroken, LinkClosed
from firmware_proto.messages import Message, nack_for_error
from firmware_proto.routing import DropReason, RouteContext, outgoing, route
from tilenet.agent.config import AgentConfig, initial_variables
from tilenet.agent.dispatch import RULES, Refused, Reply
from tilenet.agent.faults import NO_FAULTS, AgentFaults
from tilenet.agent.handlers_config import ConfigHandlers
from tilenet.agent.handlers_enumeration import EnumerationHandlers
from tilenet.agent.handlers_link_test import LinkTestHandlers
from tilenet.agent.handlers_motion import MotionHandlers
from tilenet.agent.handlers_neighbours import NeighbourHandlers
from tilenet.agent.handlers_requests import RequestHandlers
from tilenet.agent.neighbours import NeighbourTable
from tilenet.agent.persistence import MemoryStore, StoreError, TileStore
from tilenet.agent.ports import CARDINAL, PortState
from tilenet.agent.staging import PendingStart as _PendingStart
from tilenet.agent.staging import Pose
from tilenet.agent.staging import Staged as _Staged
from tilenet.agent.streaming import StreamPacer, stream_rate_cap
from tilenet.agent.ticker import DeadlineTimer, SharedTicker
from tilenet.agent.watchdog import HeartbeatWatchdog
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles, saturate_pose
from tilenet.motor_driver import Calibration, MotorDriver
from tilenet.setpoints import Mode, Setpoint, SetpointError, SetpointGenerator

__all__ = ["AgentCore", "AgentCounters", "TileAgent"]

_log = structlog.get_logger("tilenet.agent")

_TWO_PI = 2.0 * math.pi
_HALF_PI = math.pi / 2
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
Handler = Callable[["AgentCore", Message, PortState, float], "m.Body | None"]
_DISPATCH: dict[int, tuple[Handler, Reply, bool, bool]] | None = None


def _dispatch_table() -> dict[int, tuple[Handler, Reply, bool, bool]]:
    """RULES resolved to TileAgent functions once per process (shared by every agent)."""
    global _DISPATCH
    if _DISPATCH is None:
        _DISPATCH = {
            t: (getattr(TileAgent, rule.handler), rule.reply, rule.motion, rule.dedup)
            for t, rule in RULES.items()
        }
    return _DISPATCH


def _wrap_pi(angle: float) -> float:
    """``angle`` mapped into [−π, π) (the wire range of δ)."""
    return (angle + math.pi) % _TWO_PI - math.pi


def _f32_floor(x: float) -> float:
    """The largest IEEE-754 binary32 value ≤ ``x``."""
    y = np.float32(x)
    if float(y) > x:
        y = np.nextafter(y, np.float32(-np.inf))
    return float(y)


def _wire_pose(delta: float, phi: float, r: float) -> Pose:
    """A pose clamped into the wire ranges (δ [−π, π), φ [0, π/2], r [0, 500] mm)."""
    return (_wrap_pi(delta), min(max(phi, 0.0), _HALF_PI), min(max(r, 0.0), 500.0))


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


class AgentCore:
    """One tile (see the module docstring): lifecycle, ports, receive path and the tick;
    :class:`TileAgent` adds the request handlers (tilenet.agent.handlers_*).

    ``links`` maps ports (physical, tile frame) to their Link; missing ports are
    unconnected. ``driver`` is the tile's motors. ``array`` supplies the tile
    geometry (θ limits, vel/acc limits, IK) and the shared ``strain_margin``;
    ``config`` the agent's rates and sizes; ``store`` where calibration and
    configuration persist (default: a fresh in-memory store); ``unique_id`` the
    hardware serial reported in Info (≤ 16 bytes); ``faults`` deliberate
    misbehaviours for the conformance self-test (default none).
    """

    def __init__(
        self,
        links: Mapping[Port, Link | None],
        driver: MotorDriver,
        *,
        array: ArrayGeometry | None = None,
        config: AgentConfig | None = None,
        store: TileStore | None = None,
        unique_id: bytes = b"\x00" * 8,
        faults: AgentFaults = NO_FAULTS,
        name: str = "tile",
        ticker: SharedTicker | None = None,
    ) -> None:
        if len(unique_id) > 16:
            raise ValueError(f"unique_id must be ≤ 16 bytes, got {len(unique_id)}")
        self.name = name
        self.config = config or AgentConfig()
        self.array = array or ArrayGeometry()
        self.driver = driver
        self.store: TileStore = store if store is not None else MemoryStore()
        self.unique_id = bytes(unique_id)
        self.faults = faults
        self.ticker = ticker
        cfg = self.config
        self.ports: dict[Port, PortState] = {
            p: PortState(p, links.get(p), tx_limit=cfg.tx_queue_frames)
            for p in (*CARDINAL, Port.USB)
        }
        self.counters = AgentCounters()
        # Identity learned at enumeration.
        self.address = UNASSIGNED
        self.yaw_turns = 0
        self._set_yaw(0)
        self.root: int | None = None
        self.host_attached = False
        self.grid_rows = 0
        self.grid_cols = 0
        self._ctx = RouteContext(me=UNASSIGNED, links_up=frozenset())
        self._links_up: frozenset[Port] = frozenset()  # array directions
        self._seq = 0
        self._flood = DedupCache[None](cfg.dedup_entries)
        self._commands = DedupCache[m.Body](cfg.dedup_entries)
        self._echoed = DedupCache[None](cfg.dedup_entries)  # forward_to_arrival_port fault only
        self.neighbours = NeighbourTable(stale_after=cfg.link_timeout)
        self.stream = StreamPacer()
        self._stream_dst = HOST
        self.watchdog = HeartbeatWatchdog(
            cfg.heartbeat_timeout, never_latch=faults.never_latch_heartbeat
        )
        # Runtime variables and the tile geometry they imply (set in _boot).
        self.variables: dict[ConfigKey, float] = {}
        self.tile: TileGeometry = self.array.tile
        self.generator: SetpointGenerator | None = None
        self.setpoint: Setpoint | None = None
        self.measured: np.ndarray = _ZERO3
        self._target_pose: Pose = (0.0, 0.0, 0.0)
        self._current_pose: Pose = (0.0, 0.0, 0.0)
        self._current_pose_key: tuple[float, float, float, int] | None = None
        self._saturated = False
        self._safe_hold = False
        self._calibrated = False
        self._calibration_persisted = False
        self._staged: _Staged | None = None
        self._pending: _PendingStart | None = None
        self._period = 1.0 / cfg.setpoint_rate_hz
        self._next_housekeeping = 0.0
        self._announce_frame: bytes | None = None
        self._next_link_state = 0.0
        #: Up links of each neighbour (by array direction), from their LinkState.
        self._neighbour_links: dict[Port, frozenset[Port]] = {}
        self._announce_key: tuple[Pose, Pose, int] | None = None
        self._stop = asyncio.Event()
        self._running = False
        self._tg: asyncio.TaskGroup | None = None
        #: Our own setpoint clock when not attached to a shared ticker.
        self.timer = DeadlineTimer(self._period, self._tick)
        #: Loop time of the tick at which the last committed move started (tests, benches).
        self.last_commit_tick: float | None = None
        #: Requested start time of the last committed move, loop s.
        self.last_commit_start: float | None = None
        #: Loop time the last accepted Commit was received.
        self.last_commit_rx: float | None = None
        self._dispatch = _dispatch_table()

    # ------------------------------------------------------------------ lifecycle

    async def run(self) -> None:
        """Run the tile until :meth:`close` or cancellation; leaves the motors in safe hold."""
        if self._running:
            raise RuntimeError(f"{self.name}: run() is already active")
        self._running = True
        loop = asyncio.get_running_loop()
        self._boot(loop.time())
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                tasks: list[asyncio.Task[None]] = []
                for ps in self.ports.values():
                    if ps.link is not None:
                        port = ps.port.name
                        tasks.append(
                            tg.create_task(self._reader(ps), name=f"{self.name}.rx.{port}")
                        )
                        tasks.append(tg.create_task(ps.writer(), name=f"{self.name}.tx.{port}"))
                self._schedule_ticks()
                await self._stop.wait()
                for task in tasks:
                    task.cancel()
        finally:
            if self.ticker is not None:
                self.ticker.detach(id(self))
            self.timer.cancel()
            self._tg = None
            self._running = False
            self._stop.clear()  # a later run() starts afresh (a restarted tile)
            self._final_hold(loop.time())

    def _schedule_ticks(self) -> None:
        """Tick from the shared ticker when its period is ours, else from our own timer."""
        ticker = self.ticker
        if ticker is not None and abs(ticker.period - self._period) < 1e-12:
            self.timer.cancel()
            ticker.attach(id(self), self._tick)
            return
        if ticker is not None:
            ticker.detach(id(self))
        if self.timer.period != self._period or not self.timer.running:
            self.timer.period = self._period
            self.timer.start()

    def close(self) -> None:
        """Ask :meth:`run` to end (it returns after leaving the motors in safe hold)."""
        self._stop.set()

    def _boot(self, now: float) -> None:
        """Load persisted calibration and configuration; hold where the legs are."""
        cal = None
        try:
            rec = self.store.load("calibration")
            if rec is not None:
                cal = Calibration(
                    zero_offset=tuple(float(z) for z in rec["zero_offset"]),  # type: ignore[arg-type]
                    direction=tuple(int(d) for d in rec["direction"]),  # type: ignore[arg-type]
                )
        except (StoreError, KeyError, TypeError, ValueError) as exc:
            _log.warning("calibration_not_loaded", tile=self.name, error=str(exc))
        if cal is not None:
            self.driver.set_calibration(cal)
            self._calibrated = True
            self._calibration_persisted = True
        stored = None
        try:
            stored = self.store.load("config")
        except StoreError as exc:
            _log.warning("config_not_loaded", tile=self.name, error=str(exc))
        self.variables = initial_variables(self.array, self.config, stored)
        self._apply_variables()
        self.watchdog.set_timeout(self.variables[ConfigKey.HEARTBEAT_TIMEOUT], now)
        self._period = 1.0 / self.variables[ConfigKey.SETPOINT_RATE]
        self.driver.energise(True, now)
        self._hold_measured(now)
        self._target_pose = self._current_pose
        self._next_housekeeping = now

    def _apply_variables(self) -> None:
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

    def _final_hold(self, now: float) -> None:
        """Safe hold on the way out: energised, holding the last measured angles."""
        try:
            self._hold_measured(now)
            gen = self.generator
            if gen is not None:
                sp = gen.tick(now)
                self.driver.command(sp.theta, sp.velocity_ff, now)
        except Exception as exc:  # the motors must not be left moving because of a log line
            _log.error("final_hold_failed", tile=self.name, error=repr(exc))

    # ------------------------------------------------------------------ identity helpers

    @property
    def coord(self) -> tuple[int, int] | None:
        """(row, col) learned at enumeration, or None."""
        return tile_coord(self.address) if is_tile_address(self.address) else None

    @property
    def enumerated(self) -> bool:
        return is_tile_address(self.address)

    @property
    def latched(self) -> bool:
        """Emergency-stop or watchdog latch set (motion commands are refused)."""
        gen = self.generator
        return self.watchdog.latched or (gen is not None and gen.estopped)

    @property
    def yaw(self) -> float:
        """Mounting yaw, rad (CCW)."""
        return self.yaw_turns * _HALF_PI

    @property
    def executed(self) -> int:
        return self.counters.executed

    @property
    def mode(self) -> TileMode:
        gen = self.generator
        if gen is not None and gen.estopped:
            return TileMode.ESTOP
        if self.watchdog.latched or self._safe_hold:
            return TileMode.SAFE_HOLD
        if gen is not None and gen.mode is Mode.VIBRATE:
            return TileMode.VIBRATING
        sp = self.setpoint
        if sp is not None and sp.moving:
            return TileMode.MOVING
        return TileMode.IDLE

    def _set_yaw(self, yaw: int) -> None:
        """Set the mounting yaw and the port ↔ array-direction tables it implies."""
        self.yaw_turns = yaw
        # Indexed by Port value (USB = 4 maps to itself); avoids building IntEnum
        # members on the receive path.
        self._port_dir: tuple[Port, ...] = (
            *(direction_of_port(p, yaw) for p in CARDINAL),
            Port.USB,
        )
        self._dir_port: tuple[Port, ...] = (
            *(port_of_direction(d, yaw) for d in CARDINAL),
            Port.USB,
        )

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    def decode_error_counts(self) -> tuple[int, ...]:
        """Decoder error counters summed over every port, ERROR_KINDS order."""
        totals = [0] * len(ERROR_KINDS)
        for ps in self.ports.values():
            for i, n in enumerate(ps.decoder.error_counts()):
                totals[i] += n
        return tuple(totals)

    # ------------------------------------------------------------------ link state

    def _refresh_links(self, now: float) -> None:
        timeout = self.config.link_timeout
        up = frozenset(self._port_dir[p] for p in CARDINAL if self.ports[p].is_up(now, timeout))
        if up != self._links_up:
            self._links_up = up
            self._rebuild_ctx()
            self._send_link_state(now)

    def _rebuild_ctx(self) -> None:
        self._ctx = RouteContext(
            me=self.address,
            links_up=self._links_up,
            root=self.root,
            host_attached=self.host_attached,
            rows=self.grid_rows,
            cols=self.grid_cols,
            neighbour_links=self._neighbour_links,
        )

    def _send_link_state(self, now: float) -> None:
        """LinkState (my up links by array direction) on every connected cardinal port.

        Sent once enumerated, on every change and every ``linkstate_period``
        (docs/protocol.md §9.4); neighbours use it for the one-hop look-ahead.
        """
        if not self.enumerated:
            return
        self._next_link_state = now + self.config.linkstate_period
        up = self._links_up
        msg = Message(
            m.LinkState(tuple(d in up for d in CARDINAL)),
            seq=self._next_seq(),
            src=self.address,
            dst=LOCAL,
            hop_limit=0,
        )
        frame = encode(msg.forwarded())
        for p in CARDINAL:
            ps = self.ports[p]
            if ps.link is not None:
                ps.send(frame)

    def port_up(self, port: Port, now: float) -> bool:
        """Whether physical ``port`` is usable at ``now``."""
        ps = self.ports[port]
        if port is Port.USB:
            return ps.link is not None and not ps.broken
        return ps.is_up(now, self.config.link_timeout)

    # ------------------------------------------------------------------ I/O tasks

    async def _reader(self, ps: PortState) -> None:
        link = ps.link
        assert link is not None
        loop = asyncio.get_running_loop()
        retry = self.config.link_retry
        while True:
            try:
                chunk = await link.receive()
            except LinkClosed:
                return
            except LinkBroken:
                if not ps.broken:
                    ps.broken = True
                    ps.decoder.reset()
                    self._refresh_links(loop.time())
                await asyncio.sleep(retry)
                continue
            now = loop.time()
            if ps.broken:
                ps.broken = False
            if ps.disabled:
                continue  # LinkDisable: behave as a cut cable
            for item in ps.decoder.feed(chunk):
                try:
                    if type(item) is Message:
                        self._on_message(ps, item, now)
                    else:
                        self._on_error(ps, item, now)  # type: ignore[arg-type]
                except Exception as exc:  # a bug on the receive path must not kill the tile
                    self.counters.handler_errors += 1
                    _log.error("receive_failed", tile=self.name, item=repr(item), error=repr(exc))

    def _send_on(self, port: Port, msg: Message) -> bool:
        """Encode and queue ``msg`` on physical ``port`` (hops + 1 on cardinal links)."""
        ps = self.ports[port]
        if ps.link is None:
            return False
        try:
            frame = encode(msg if port is Port.USB else msg.forwarded())
        except FrameTooLong as exc:
            _log.error("frame_too_long", tile=self.name, type=msg.type, error=str(exc))
            return False
        return ps.send(frame)

    def _originate(self, msg: Message, now: float) -> None:
        """Send a frame this tile created (reply or report) by the routing rules."""
        decision = route(self._ctx, msg, None)
        if decision.deliver:
            return  # addressed to ourselves: nothing to send
        if not decision.forward:
            self.counters.route_drops += 1
            return
        self._forward(msg, decision.forward, None)

    def _forward(self, msg: Message, directions: tuple[Port, ...], arrival: Port | None) -> None:
        """Send ``msg`` toward each array direction (or USB); hops + 1 on cardinal links."""
        cardinal_frame: bytes | None = None
        usb_frame: bytes | None = None
        targets = list(directions)
        if self.faults.forward_to_arrival_port:
            self._echo(msg.src, msg.seq, arrival, targets)
        for d in targets:
            try:
                if d is Port.USB:
                    if usb_frame is None:
                        usb_frame = encode(outgoing(msg, Port.USB))
                    self.ports[Port.USB].send(usb_frame)
                else:
                    if cardinal_frame is None:
                        cardinal_frame = encode(outgoing(msg, d))
                    self.ports[self._dir_port[d]].send(cardinal_frame)
            except FrameTooLong:
                self.counters.route_drops += 1
                return
        self.counters.forwarded += 1

    # ------------------------------------------------------------------ receive path

    def _on_error(self, ps: PortState, err: ProtocolError, now: float) -> None:
        """A frame that failed to decode: counted by the decoder; nack if intact."""
        if isinstance(err, CrcError) and self.faults.accept_bad_crc:
            # Deliberate fault: repair the CRC and execute the corrupt frame anyway.
            msg = self._repair_crc(err.frame)
            if msg is not None:
                self.counters.bad_crc_accepted += 1
                self._on_message(ps, msg, now)
            return
        if isinstance(err, HeaderError):
            self._on_intact_unusable(ps, err, now)

    def _on_intact_unusable(self, ps: PortState, err: HeaderError, now: float) -> None:
        """An intact frame we cannot execute (other version, type or schema; bad body).

        The header is trustworthy, so it is routed like any frame: forwarded raw
        (hops + 1, CRC recomputed) when it is for someone else, flooded once when
        broadcast, and nacked when it is for us (a broadcast is never answered).
        """
        h = err.header
        arrival = self._port_dir[ps.port]
        if h.dst == BROADCAST:
            if self._flood.seen(h.src, h.seq, now):
                return
            decision = route(self._ctx, h, arrival)
            self._forward_raw(err.frame, h.hops, decision.forward, arrival)
            return
        if h.dst == LOCAL or h.dst == self.address:
            if not h.flags & Flags.RESPONSE:
                self._reply_route(ps, h.dst == LOCAL, nack_for_error(err, src=self.address))
            return
        decision = route(self._ctx, h, arrival)
        if decision.forward:
            self._forward_raw(err.frame, h.hops, decision.forward, arrival)
        else:
            self.counters.route_drops += 1

    def _forward_raw(
        self, frame: bytes, hops: int, directions: tuple[Port, ...], arrival: Port | None
    ) -> None:
        """Forward an undecodable-but-intact COBS block: only hops changes (as MAVLink does)."""
        try:
            raw = bytearray(cobs_decode(frame))
        except CobsError:
            return
        usb = cobs_encode(bytes(raw)) + b"\x00"
        raw[10] = min(hops + 1, 0xFF)  # header byte 10 = hops (firmware_proto.header)
        raw[-4:] = zlib.crc32(bytes(raw[:-4])).to_bytes(4, "little")
        cardinal = cobs_encode(bytes(raw)) + b"\x00"
        targets = list(directions)
        if self.faults.forward_to_arrival_port:
            h = Header.unpack(bytes(raw))
            self._echo(h.src, h.seq, arrival, targets)
        for d in targets:
            if d is Port.USB:
                self.ports[Port.USB].send(usb)
            else:
                self.ports[self._dir_port[d]].send(cardinal)
        self.counters.forwarded += 1

    def _echo(self, src: int, seq: int, arrival: Port | None, targets: list[Port]) -> None:
        """Deliberate fault: also send the frame back out of its arrival port.

        Once per (src, seq) per tile, so the fault is visible (the host sees its
        own frames come back; neighbours get copies) without a forwarding storm.
        """
        if arrival is None or arrival in targets:
            return
        if not self._echoed.seen(src, seq, asyncio.get_running_loop().time()):
            targets.append(arrival)

    @staticmethod
    def _repair_crc(frame: bytes) -> Message | None:
        try:
            raw = bytearray(cobs_decode(frame))
        except CobsError:
            return None
        if len(raw) < 17:
            return None
        raw[-4:] = zlib.crc32(bytes(raw[:-4])).to_bytes(4, "little")
        result = decode_frame(cobs_encode(bytes(raw)))
        return result if isinstance(result, Message) else None

    def _on_message(self, ps: PortState, msg: Message, now: float) -> None:
        ps.rx_frames += 1
        last = ps.last_rx
        ps.last_rx = now
        port = ps.port
        if port is not Port.USB and (last is None or now - last > self.config.link_timeout):
            self._refresh_links(now)  # the link just came (back) up
        arrival = self._port_dir[port]
        dst = msg.dst
        if dst == BROADCAST:
            if self._flood.seen(msg.src, msg.seq, now):
                self.counters.flood_duplicates += 1
                if self.faults.execute_duplicates:
                    self._deliver(ps, msg, now)  # deliberate fault: run it again
                return
            decision = route(self._ctx, msg, arrival)
            if decision.forward:
                self._forward(msg, decision.forward, arrival)
            self._deliver(ps, msg, now)
            return
        if dst == LOCAL:
            self._deliver(ps, msg, now)
            return
        if dst == HOST and port is Port.USB:
            return  # a host frame looped back to us; never send it back
        decision = route(self._ctx, msg, arrival)
        if decision.deliver:
            self._deliver(ps, msg, now)
        elif decision.forward:
            self._forward(msg, decision.forward, arrival)
        else:
            self.counters.route_drops += 1
            reason = decision.drop
            if (
                msg.flags & Flags.ACK_REQUESTED
                and not msg.flags & Flags.RESPONSE
                and reason in (DropReason.NO_ROUTE, DropReason.HOP_LIMIT)
            ):
                code = NackCode.HOP_LIMIT if reason is DropReason.HOP_LIMIT else NackCode.NO_ROUTE
                self._reply_route(ps, False, msg.nack(code, src=self.address, detail=msg.dst))

    def _deliver(self, ps: PortState, msg: Message, now: float) -> None:
        """Execute a request addressed to this tile (or LOCAL, or broadcast)."""
        flags = msg.flags
        if flags & Flags.RESPONSE:
            self.counters.responses_ignored += 1
            return
        entry = self._dispatch.get(msg.type)
        if entry is None:
            self.counters.responses_ignored += 1  # a reply type sent as a request
            return
        handler, reply_kind, motion, dedup = entry
        unicast = msg.dst != BROADCAST
        # Keyed on the body too: a different request reusing a (src, seq) in the
        # window is a new command, not a retransmission to answer from the cache.
        same = None if self.faults.replay_other_requests else msg.body
        if dedup and unicast and self._commands.seen(msg.src, msg.seq, now, same):
            self.counters.duplicates += 1
            if not self.faults.execute_duplicates:
                cached = self._commands.reply_for(msg.src, msg.seq)
                if cached is not None:
                    self._reply(ps, msg, cached)
                return
        body: m.Body | None
        try:
            if motion and self.latched:
                raise Refused(NackCode.LATCHED, 0, "a latch is set; send Resume")
            body = handler(self, msg, ps, now)
        except Refused as r:
            self.counters.refused += 1
            body = m.Nack(msg.type, r.code, msg.hops, r.detail)
        except Exception as exc:  # a handler bug must not kill the tile
            self.counters.handler_errors += 1
            _log.error("handler_failed", tile=self.name, type=msg.type, error=repr(exc))
            body = m.Nack(msg.type, NackCode.INTERNAL, msg.hops, 0)
        else:
            if reply_kind is not Reply.NONE:
                self.counters.executed += 1
            if body is None and reply_kind is Reply.ACK and flags & Flags.ACK_REQUESTED:
                body = m.Ack(msg.type, msg.hops)
            elif not flags & Flags.ACK_REQUESTED and not msg.body.CONTRACT.query:
                body = None  # the flag rule (firmware_proto.contract): success unasked is silent
        if body is None or not unicast or reply_kind is Reply.NONE:
            return
        if dedup:
            self._commands.store_reply(msg.src, msg.seq, body)
        self._reply(ps, msg, body)

    def _reply(self, ps: PortState, request: Message, body: m.Body) -> None:
        self._reply_route(ps, request.dst == LOCAL, request.reply(body, src=self.address))

    def _reply_route(self, ps: PortState, link_local: bool, reply: Message) -> None:
        """Send a reply: back out of the arrival port for link-local requests and
        for the host talking to us directly on USB; otherwise by routing."""
        if link_local or (ps.port is Port.USB and reply.dst == HOST):
            self._send_on(ps.port, reply)
            return
        decision = route(self._ctx, reply, None)
        if decision.forward:
            self._forward(reply, decision.forward, None)
        elif not decision.deliver:
            # Unroutable (e.g. not enumerated): the arrival port is the only way back.
            self._send_on(ps.port, reply)

    # ------------------------------------------------------------------ the setpoint loop

    def _tick(self, now: float) -> None:
        """One setpoint period at loop time ``now`` (s)."""
        gen = self.generator
        assert gen is not None
        pending = self._pending
        if pending is not None and now >= pending.start:
            self._pending = None
            self._start_committed(pending, now)
        sp = gen.tick(now)
        self.setpoint = sp
        driver = self.driver
        driver.command(sp.theta, sp.velocity_ff, now)
        self.measured = driver.read_angles(now)
        self.counters.ticks += 1
        wd = self.watchdog
        deadline = wd.deadline
        if deadline is not None and now >= deadline and wd.check(now):
            self._on_watchdog_trip(now)
        if now >= self._next_housekeeping:
            self._housekeeping(now)
        stream = self.stream
        due = stream.next_due
        if due is not None and now >= due and stream.due(now):
            self._send_state(self._stream_dst, now)

    def _housekeeping(self, now: float) -> None:
        period = self.config.neighbour_period
        self._next_housekeeping = now + period
        self._refresh_links(now)
        self._announce_pose(now)
        if now >= self._next_link_state:
            self._send_link_state(now)

    def _announce_pose(self, now: float) -> None:
        """NeighbourPose (current, target) on every connected cardinal link.

        At rest the content repeats every period; the encoded frame is reused
        (same seq: NeighbourPose is not de-duplicated), which keeps the
        periodic exchange — also the links' liveness signal — cheap.
        """
        key = (self._current_pose_now(now), self._target_pose, self.address)
        frame = self._announce_frame
        if frame is None or key != self._announce_key:
            msg = Message(
                m.NeighbourPose(*key[0], *key[1]),
                seq=self._next_seq(),
                src=self.address,
                dst=LOCAL,
                hop_limit=1,
            )
            frame = self._announce_frame = encode(msg.forwarded())
            self._announce_key = key
        for p in CARDINAL:
            ps = self.ports[p]
            if ps.link is not None:
                ps.send(frame)

    def _current_pose_now(self, now: float) -> Pose:
        """Array-frame pose from the measured angles (FK only when they changed)."""
        measured = self.measured
        key = (float(measured[0]), float(measured[1]), float(measured[2]), self.yaw_turns)
        if key != self._current_pose_key:
            self._current_pose = self._pose_from_theta(measured)
            self._current_pose_key = key
        return self._current_pose

    def _pose_from_theta(self, theta: np.ndarray) -> Pose:
        d, p, r = pose_from_joint_angles(theta, self.tile)
        return _wire_pose(float(d) + self.yaw, float(p), float(r))

    # ------------------------------------------------------------------ motion helpers

    def _hold_measured(self, now: float) -> None:
        """Safe hold: a fresh generator holding the measured angles (clipped to the limits)."""
        measured = np.asarray(self.driver.read_angles(now), dtype=np.float64)
        self.measured = measured
        theta0 = np.clip(measured, self.tile.theta_min, self.tile.theta_max)
        self.generator = SetpointGenerator(self.tile, theta0, now, rate_hz=1.0 / self._period)
        self._pending = None
        self._current_pose = self._pose_from_theta(measured)
        self._current_pose_key = None

    def _on_watchdog_trip(self, now: float) -> None:
        _log.warning("watchdog_tripped", tile=self.name, address=self.address, t=now)
        estopped = self.generator is not None and self.generator.estopped
        if not estopped:
            self._hold_measured(now)
            self._target_pose = self._current_pose
        self._safe_hold = True

    def _solve_pose(
        self, delta: float, phi: float, r: float, saturate: bool
    ) -> tuple[np.ndarray, Pose, bool]:
        """IK of an array-frame pose in this tile's frame → (θ, pose taken, saturated).

        The pose taken keeps the requested δ and r exactly (as received) and
        reports φ ≤ requested. Raises Refused(UNREACHABLE_POSE, IKFailure code).
        """
        delta_tile = (delta - self.yaw) % _TWO_PI
        sol = joint_angles_from_pose(delta_tile, phi, r, self.tile)
        if bool(sol.ok):
            return np.asarray(sol.theta, dtype=np.float64).reshape(3), (delta, phi, r), False
        if not saturate:
            raise Refused(NackCode.UNREACHABLE_POSE, int(sol.reason), "pose outside the workspace")
        sat = saturate_pose(delta_tile, phi, r, self.tile)
        if not bool(sat.ok):
            raise Refused(
                NackCode.UNREACHABLE_POSE, int(sol.reason), "not even flat is reachable at r"
            )
        # Report (and move to) a φ that survives the wire's float32 rounding: the
        # largest float32 not above the boundary, so the reported pose is reachable.
        phi_taken = min(_f32_floor(float(sat.phi)), phi)
        sol = joint_angles_from_pose(delta_tile, phi_taken, r, self.tile)
        if not bool(sol.ok):
            raise Refused(NackCode.UNREACHABLE_POSE, int(sol.reason), "saturation failed")
        theta = np.asarray(sol.theta, dtype=np.float64).reshape(3)
        return theta, (delta, phi_taken, r), True

    def _check_strain(self, pose: Pose, now: float) -> None:
        coord = self.coord
        if coord is None:
            return
        found = self.neighbours.violation(pose, coord, self.array, now)
        if found is not None:
            direction, violation = found
            raise Refused(NackCode.STRAIN_LIMIT, int(direction), str(violation))

    def _start_move(self, theta: np.ndarray, pose: Pose, now: float, saturated: bool) -> None:
        gen = self.generator
        assert gen is not None
        try:
            gen.move_to(theta, now)
        except SetpointError as exc:
            raise Refused(NackCode.JOINT_LIMIT, 0, str(exc)) from None
        self._target_pose = pose
        self._saturated = saturated
        self._safe_hold = False
        self._pending = None
        self._announce_pose(now)

    def _start_committed(self, pending: _PendingStart, now: float) -> None:
        gen = self.generator
        assert gen is not None
        try:
            # Planned from the requested start time: the profile runs on the continuous
            # clock, so tiles whose ticks are not aligned still start together.
            gen.move_to(pending.theta, min(pending.start, now))
        except SetpointError as exc:
            _log.warning("commit_refused", tile=self.name, error=str(exc))
            return
        self._target_pose = pending.pose
        self._safe_hold = False
        self.last_commit_tick = now
        self.last_commit_start = pending.start
        self._announce_pose(now)

    # ------------------------------------------------------------------ state reports

    def state_report(self, now: float) -> m.StateReport:
        gen = self.generator
        assert gen is not None
        sp = self.setpoint
        faults = Fault.NONE
        if self.watchdog.latched:
            faults |= Fault.WATCHDOG_LATCHED
        if gen.estopped:
            faults |= Fault.ESTOP_LATCHED
        if not self._calibrated:
            faults |= Fault.NOT_CALIBRATED
        if not self.enumerated:
            faults |= Fault.NOT_ENUMERATED
        if self._saturated:
            faults |= Fault.SATURATED
        target = np.clip(gen.target, -math.pi, math.pi)
        measured = np.clip(self.measured, -math.pi, math.pi)
        return m.StateReport(
            *self._current_pose_now(now),
            joint_target=(float(target[0]), float(target[1]), float(target[2])),
            joint_measured=(float(measured[0]), float(measured[1]), float(measured[2])),
            moving=bool(sp is not None and sp.moving),
            mode=self.mode,
            faults=int(faults),
            decode_errors=tuple(min(n, 0xFFFFFFFF) for n in self.decode_error_counts()),
            route_drops=min(self.counters.route_drops, 0xFFFFFFFF),
            executed=min(self.counters.executed, 0xFFFFFFFF),
        )

    def _send_state(self, dst: int, now: float) -> None:
        msg = Message(self.state_report(now), seq=self._next_seq(), src=self.address, dst=dst)
        if dst == HOST and self.host_attached:
            self._send_on(Port.USB, msg)
        else:
            self._originate(msg, now)

    def neighbour_report(self, now: float) -> m.NeighbourReport:
        return m.NeighbourReport(
            yaw=self.yaw_turns,
            link_up=tuple(self.port_up(p, now) for p in CARDINAL),
            neighbour=tuple(self.ports[p].neighbour for p in CARDINAL),
            neighbour_port=tuple(self.ports[p].neighbour_port for p in CARDINAL),
            miswired=tuple(self.ports[p].miswired for p in CARDINAL),
        )

    def _start_stream(self, rate: float, dst: int, now: float) -> float:
        n_tiles = max(1, self.grid_rows * self.grid_cols)
        cap = stream_rate_cap(
            n_tiles, self.variables[ConfigKey.LINK_BAUD], self.config.stream_share
        )
        self._stream_dst = dst
        granted = self.stream.start(rate, cap, now)
        self.variables[ConfigKey.STREAM_RATE] = granted
        return granted


class TileAgent(
    EnumerationHandlers,
    RequestHandlers,
    MotionHandlers,
    NeighbourHandlers,
    ConfigHandlers,
    LinkTestHandlers,
    AgentCore,
):
    """One tile (see the module docstring and :class:`AgentCore` for the arguments)."""
