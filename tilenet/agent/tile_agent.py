"""The tile agent's shell: lifecycle and I/O around the firmware-shaped core.

Theory of operation
-------------------
A :class:`TileAgent` owns five ports (N, E, S, W in its own frame, and USB; any
may be unconnected) and a :class:`~tilenet.motor_driver.MotorDriver`. It builds
the core once — :class:`~tilenet.agent.state.AgentState` (plain data), port I/O
(:class:`~tilenet.agent.network.Network`), the Motion service
(:class:`~tilenet.agent.motion.Motion`), the reply cache and the handler table —
and bundles them as an :class:`~tilenet.agent.context.AgentContext`. Then
:meth:`TileAgent.run` starts, under one ``asyncio.TaskGroup``:

* a **reader** per connected port: bytes → the port's ``Decoder`` → each message
  to :func:`tilenet.agent.receive.on_message`, each protocol error to
  :func:`~tilenet.agent.receive.on_error`; nothing in there awaits, so a frame is
  routed and executed in one step, as firmware does in its UART poll loop;
* a **writer** per connected port draining its transmit queue
  (:meth:`~tilenet.agent.ports.PortState.writer`);
* the **setpoint loop**: :func:`tilenet.agent.setpoint_loop.tick` every
  ``1/setpoint_rate`` s on absolute deadlines — by the agent's own
  :class:`~tilenet.agent.ticker.DeadlineTimer` (a ``call_at`` chain cancelled when
  :meth:`run` ends) or, in a simulator, a shared
  :class:`~tilenet.agent.ticker.SharedTicker`. Under a ``quiescent`` shared
  ticker a tile with nothing to do sleeps
  (:func:`tilenet.agent.setpoint_loop.quiet_until`) and wakes on a received
  chunk, a broken link, its next deadline or the ticker's encoder watch; its
  own timer never sleeps.

Time is only ever the running loop's clock (``loop.time()``, seconds), so the
agent is deterministic under a virtual-time loop (looptime).

Safety: nothing raises out of the receive path (errors are counted and nacked);
a Nack never moves a motor; the generator's guard keeps every setpoint within
the θ limits; when :meth:`run` ends for any reason the motors are left in
*safe hold* — energised, holding the last measured joint angles.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from functools import partial

import structlog

from firmware_proto.addresses import Port
from firmware_proto.enums import ConfigKey, TileMode
from firmware_proto.errors import ProtocolError
from firmware_proto.link import Link, LinkBroken, LinkClosed
from firmware_proto.messages import Message
from tilenet.agent.config import AgentConfig, initial_variables
from tilenet.agent.context import AgentContext
from tilenet.agent.faults import NO_FAULTS, AgentFaults
from tilenet.agent.motion import Motion
from tilenet.agent.persistence import MemoryStore, StoreError, TileStore
from tilenet.agent.ports import CARDINAL, PortState
from tilenet.agent.receive import on_error, on_message
from tilenet.agent.setpoint_loop import quiet_until, tick
from tilenet.agent.state import AgentCounters, AgentState
from tilenet.agent.table import HANDLERS
from tilenet.agent.ticker import DeadlineTimer, LateBound, SharedTicker, TickFn
from tilenet.agent.watchdog import HeartbeatWatchdog
from tilenet.geometry import ArrayGeometry
from tilenet.motor_driver import Calibration, MotorDriver

__all__ = ["TileAgent"]

_log = structlog.get_logger("tilenet.agent")


class TileAgent:
    """One tile (see the module docstring).

    ``links`` maps ports (physical, tile frame) to their Link; missing ports are
    unconnected. ``driver`` is the tile's motors. ``array`` supplies the tile
    geometry (θ limits, vel/acc limits, IK) and the shared ``strain_margin``;
    ``config`` the agent's rates and sizes; ``store`` where calibration and
    configuration persist (default: a fresh in-memory store); ``unique_id`` the
    hardware serial reported in Info (≤ 16 bytes); ``faults`` deliberate
    misbehaviours for the conformance self-test (default none); ``ticker`` a
    simulator's shared setpoint clock.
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
        cfg = config or AgentConfig()
        counters = AgentCounters()
        ports = {
            p: PortState(
                p, links.get(p), tx_limit=cfg.tx_queue_frames, decoder=faults.decoder(counters)
            )
            for p in (*CARDINAL, Port.USB)
        }
        st = AgentState.create(name, cfg, array or ArrayGeometry(), bytes(unique_id), ports)
        st.counters = counters
        st.motor = faults.motor_watch()
        net = faults.network(st)
        self.state = st
        self.faults = faults
        self.ticker = ticker
        self.ctx = AgentContext(
            st=st,
            net=net,
            motion=Motion(st, driver, net),
            store=store if store is not None else MemoryStore(),
            handlers=faults.handlers(HANDLERS),
            replies=faults.reply_cache(cfg.dedup_entries),
            retime=self._retime,
        )
        self._receive = faults.receive(on_message)
        #: One setpoint period, ``tick(now)``: the core's tick bound to this tile. The
        #: clocks look it up here at every tick (a test may wrap it while running).
        self._tick: TickFn = partial(tick, self.ctx)
        self._clock_tick = LateBound(self, "_scheduled_tick")
        #: The shared ticker while attached to it (None: our own timer ticks us).
        self._attached: SharedTicker | None = None
        #: Put to sleep by the quiescent shared ticker at the last tick.
        self._asleep = False
        self._stop = asyncio.Event()
        self._running = False
        #: Our own setpoint clock when not attached to a shared ticker.
        self.timer = DeadlineTimer(st.period, self._clock_tick)

    # ------------------------------------------------------------------ views

    @property
    def name(self) -> str:
        return self.state.name

    @property
    def driver(self) -> MotorDriver:
        """The tile's motors (replaceable before :meth:`run`, e.g. by a bench)."""
        return self.ctx.motion.driver

    @driver.setter
    def driver(self, driver: MotorDriver) -> None:
        self.ctx.motion.driver = driver

    @property
    def counters(self) -> AgentCounters:
        return self.state.counters

    @property
    def mode(self) -> TileMode:
        return self.state.mode

    @property
    def watchdog(self) -> HeartbeatWatchdog:
        return self.state.watchdog

    # ------------------------------------------------------------------ lifecycle

    async def run(self) -> None:
        """Run the tile until :meth:`close` or cancellation; leaves the motors in safe hold."""
        if self._running:
            raise RuntimeError(f"{self.name}: run() is already active")
        self._running = True
        loop = asyncio.get_running_loop()
        self.boot(loop.time())
        try:
            async with asyncio.TaskGroup() as tg:
                tasks: list[asyncio.Task[None]] = []
                for ps in self.state.ports.values():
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
            self._attached = None
            self.timer.cancel()
            self._running = False
            self._stop.clear()  # a later run() starts afresh (a restarted tile)
            self._final_hold(loop.time())

    def close(self) -> None:
        """Ask :meth:`run` to end (it returns after leaving the motors in safe hold)."""
        self._stop.set()

    def _schedule_ticks(self) -> None:
        """Tick from the shared ticker when its period is ours, else from our own timer."""
        ticker, period = self.ticker, self.state.period
        if ticker is not None and abs(ticker.period - period) < 1e-12:
            self.timer.cancel()
            if self._attached is None:
                ticker.attach(id(self), self._clock_tick)
                self._attached = ticker
            return
        if ticker is not None:
            ticker.detach(id(self))
            self._attached = None
        if self.timer.period != period or not self.timer.running:
            self.timer.period = period
            self.timer.start()

    def _scheduled_tick(self, now: float) -> None:
        """What a clock calls: the core's tick (``self._tick``, looked up now), then,
        under a quiescent shared ticker, sleep while there is nothing to do."""
        st = self.state
        before = st.measured
        if self._asleep:
            # Asleep, the encoder watch (on a board, the FOC loop) saw the reading
            # unchanged until the last period: the jump check spans one period, as
            # when ticking every period (a jump during the sleep is still caught).
            self._asleep = False
            st.motor.last_time = max(st.motor.last_time, now - st.period)
        self._tick(now)
        ticker = self._attached
        if ticker is not None and ticker.quiescent:
            until = quiet_until(self.ctx, before)
            if until is not None:
                ticker.sleep(id(self), until)
                self._asleep = True

    def _wake(self) -> None:
        """Something arrived: tick again from the next period boundary."""
        ticker = self._attached
        if ticker is not None:
            ticker.wake(id(self))

    def _retime(self) -> None:
        """The setpoint period changed (SetConfig SETPOINT_RATE): move the clock."""
        if self._running:
            self._schedule_ticks()

    def boot(self, now: float) -> None:
        """Load persisted calibration and configuration; hold where the legs are.

        :meth:`run` calls it at loop time ``now`` (s); a test may call it to use
        the core (``self.ctx``, the handlers) without an event loop.
        """
        st, ctx = self.state, self.ctx
        cal = self._load_calibration()
        if cal is not None:
            ctx.motion.driver.set_calibration(cal)
            st.calibrated = True
            st.calibration_persisted = True
        stored = None
        try:
            stored = ctx.store.load("config")
        except StoreError as exc:
            _log.warning("config_not_loaded", tile=self.name, error=str(exc))
        st.variables = initial_variables(st.array, st.config, stored)
        st.apply_variables()
        st.watchdog.set_timeout(st.variables[ConfigKey.HEARTBEAT_TIMEOUT], now)
        st.period = 1.0 / st.variables[ConfigKey.SETPOINT_RATE]
        ctx.motion.driver.energise(True, now)
        ctx.motion.hold_here(now)
        st.next_housekeeping = now

    def _load_calibration(self) -> Calibration | None:
        try:
            rec = self.ctx.store.load("calibration")
            if rec is None:
                return None
            return Calibration(
                zero_offset=tuple(float(z) for z in rec["zero_offset"]),  # type: ignore[arg-type]
                direction=tuple(int(d) for d in rec["direction"]),  # type: ignore[arg-type]
            )
        except (StoreError, KeyError, TypeError, ValueError) as exc:
            _log.warning("calibration_not_loaded", tile=self.name, error=str(exc))
            return None

    def _final_hold(self, now: float) -> None:
        """Safe hold on the way out: energised, holding the last measured angles."""
        try:
            motion = self.ctx.motion
            motion.hold_measured(now)
            gen = self.state.generator
            if gen is not None:
                sp = gen.tick(now)
                motion.driver.command(sp.theta, sp.velocity_ff, now)
        except Exception as exc:  # the motors must not be left moving because of a log line
            _log.error("final_hold_failed", tile=self.name, error=repr(exc))

    # ------------------------------------------------------------------ I/O

    def _on_message(self, ps: PortState, msg: Message, now: float) -> None:
        """One decoded frame from port ``ps`` into the receive path."""
        self._receive(self.ctx, msg, ps, now)

    async def _reader(self, ps: PortState) -> None:
        link = ps.link
        assert link is not None
        loop = asyncio.get_running_loop()
        retry = self.state.config.link_retry
        while True:
            try:
                chunk = await link.receive()
            except LinkClosed:
                return
            except LinkBroken:
                self._wake()
                if not ps.broken:
                    ps.broken = True
                    ps.decoder.reset()
                    self.ctx.net.refresh_links(loop.time())
                await asyncio.sleep(retry)
                continue
            ps.broken = False
            if not ps.disabled:  # LinkDisable: behave as a cut cable
                self._feed(ps, chunk, loop.time())

    def _feed(self, ps: PortState, chunk: bytes, now: float) -> None:
        ticker = self._attached
        if ticker is not None:
            ticker.wake(id(self))
        for item in ps.decoder.feed(chunk):
            try:
                if type(item) is Message:
                    self._on_message(ps, item, now)
                else:
                    assert isinstance(item, ProtocolError)
                    on_error(self.ctx, item, ps, now)
            except Exception as exc:  # a bug on the receive path must not kill the tile
                self.state.counters.handler_errors += 1
                _log.error("receive_failed", tile=self.name, item=repr(item), error=repr(exc))
