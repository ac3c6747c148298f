"""What every coordinator does with the array, whatever it controls: the run loop.

:class:`ArrayRuntime` owns the array side of a run — setup (enumerate,
discover, resume, strain margin), the heartbeat, state-poll and link-poll
tasks, the :class:`~tilenet.coordinator.sending.Sender` and safe hold on every
way out — and calls its subclass for the control part: :meth:`ArrayRuntime.tick`
(no I/O: step the controller or controllers at loop time ``now``, return a
result that carries the :class:`~tilenet.control.CommandSet` to send),
:meth:`ArrayRuntime._finished` (does this result end the run?),
:meth:`ArrayRuntime._tracking_ended` (has every tracker ended while the
objects are not visible?) and :meth:`ArrayRuntime._outcome`. The one-object
:class:`~tilenet.coordinator.runtime.Coordinator` and the several-object
:class:`~tilenet.coordinator.fleet.FleetCoordinator` are its two subclasses.

Time is the running loop's only (virtual time in the simulator, the wall clock
against hardware).
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable, Iterable
from typing import Generic, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from firmware_proto import messages as m
from firmware_proto.session import Nacked
from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.control.commands import CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.material_policy import MaterialDecision
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.lifecycle import safe_hold, set_up_array
from tilenet.coordinator.links import GridLink, link_poll_period_s
from tilenet.coordinator.liveness import Liveness
from tilenet.coordinator.recording import Recorder
from tilenet.coordinator.sending import Sender, SendReport
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient, ArrayTopology
from tilenet.host import requests as rq
from tilenet.host.requests import Outcome, TileRequest, Timeout
from tilenet.regions import RegionId

__all__ = ["ArrayRuntime", "TickResult"]

FloatArray = npt.NDArray[np.float64]


class TickResult(Protocol):
    """What a tick returns: at least the commands to send."""

    @property
    def commands(self) -> CommandSet: ...


R = TypeVar("R", bound=TickResult)
O = TypeVar("O")


class ArrayRuntime(ABC, Generic[R, O]):
    """The array side of a run; see the module docstring.

    ``config`` gives the runtime settings and the material policy; ``events``
    is the sink everything is emitted on (default: a new one that logs with
    structlog); ``recorder`` (optional) is subscribed to it. ``on_tick``
    (optional) is awaited after every tick with the tick's result.
    ``link_poll_s`` is the shortest period (loop s) between link polls during
    a run (None: links are judged at discovery only).
    """

    def __init__(
        self,
        client: ArrayClient,
        geometry: ArrayGeometry,
        config: ControllerConfig,
        *,
        recorder: Recorder | None = None,
        events: EventSink | None = None,
        on_tick: Callable[[R], Awaitable[None]] | None = None,
        link_poll_s: float | None = 1.0,
    ) -> None:
        if link_poll_s is not None and not link_poll_s > 0:
            raise ValueError(f"link_poll_s must be > 0 s or None, got {link_poll_s}")
        self.client = client
        self.config = config
        self.geometry = geometry
        self.events = events if events is not None else EventSink()
        if recorder is not None:
            self.events.record_to(recorder)
        self.on_tick = on_tick
        self.shape = (geometry.rows, geometry.cols)
        self.link_poll_s = link_poll_s
        self.topology: ArrayTopology | None = None
        #: Each tile's pose as last reported (PoseTaken / StateReport), array frame.
        self.poses: FloatArray = np.empty((*self.shape, 3))
        self.poses[...] = NEUTRAL_POSE
        self.liveness = Liveness(
            self.shape, dead_after=self.config.runtime.dead_after, events=self.events
        )
        self.sender = Sender(client, self.config, self.poses, self.liveness, self.events)
        self.ticks = 0
        self._set_up = False
        self._tracker_ended = False
        self._stop_requested = False

    # ------------------------------------------------------------------ the control part

    @abstractmethod
    def tick(self, now: float) -> R:
        """One control step at loop time ``now`` (no I/O); emits what it did."""

    @abstractmethod
    def _finished(self, result: R) -> bool:
        """Whether ``result`` ends the run (when the run stops once done)."""

    @abstractmethod
    def _tracking_ended(self, result: R) -> bool:
        """Whether every tracker has ended while nothing is visible (nothing will come back)."""

    @abstractmethod
    def _outcome(self, elapsed: float, timed_out: bool) -> O:
        """How the run ended, after ``elapsed`` loop seconds; emitted by the subclass."""

    # ------------------------------------------------------------------ state

    @property
    def tiles(self) -> list[TileIndex]:
        """Every tile of the grid, row-major."""
        return self.liveness.tiles

    @property
    def live_tiles(self) -> list[TileIndex]:
        return self.liveness.live_tiles

    @property
    def dead(self) -> set[TileIndex]:
        return self.liveness.dead

    @property
    def dead_links(self) -> set[GridLink]:
        return self.liveness.dead_links

    @property
    def commands_sent(self) -> int:
        return self.sender.commands_sent

    @property
    def refusals(self) -> int:
        return self.sender.refusals

    @property
    def material_counts(self) -> dict[str, int]:
        return self.sender.material_counts

    # ------------------------------------------------------------------ setup

    async def setup(self, *, enumerate_array: bool = True) -> ArrayTopology:
        """Enumerate, discover, resume, read the strain margin; plan around what is missing.

        Raises :class:`~firmware_proto.session.SessionError` if the USB tile does not answer.
        """
        self.topology, self.geometry = await set_up_array(
            self.client,
            self.geometry,
            self.liveness,
            self.events,
            self.config.runtime,
            enumerate_array=enumerate_array,
        )
        self._set_up = True
        return self.topology

    # ------------------------------------------------------------------ run

    async def run(self, *, max_time_s: float | None = None, stop_when_done: bool = True) -> O:
        """Set up (if not yet), then tick until the run ends or ``max_time_s`` (loop s).

        Every tile is left in safe hold on the way out, also on error or cancellation.
        """
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        timed_out = False
        # run() may be called again (one leg of a cycle per call): start each afresh.
        self._stop_requested = False
        self._tracker_ended = False
        try:
            if not self._set_up:
                await self.setup()
            t0 = loop.time()
            async with asyncio.TaskGroup() as tg:
                beats = self.client.session.keep_alive(self.config.runtime.heartbeat_s)
                tasks = [
                    tg.create_task(beats, name="heartbeats"),
                    tg.create_task(self._every(self.config.runtime.poll_s, self.poll), name="poll"),
                ]
                if self.link_poll_s is not None:
                    tasks.append(
                        tg.create_task(
                            self._every(self.link_period_s, self.poll_links), name="links"
                        )
                    )
                try:
                    timed_out = await self._control_loop(t0, max_time_s, stop_when_done)
                finally:
                    for task in tasks:
                        task.cancel()
        finally:
            await self.safe_hold()
        return self._outcome(loop.time() - t0, timed_out)

    async def _control_loop(
        self, t0: float, max_time_s: float | None, stop_when_done: bool
    ) -> bool:
        """Tick until the run ends; True if it ended on ``max_time_s``."""
        loop = asyncio.get_running_loop()
        tick = self.config.runtime.tick_s
        deadline = t0
        while True:
            now = loop.time()
            result = self.tick(now)
            await self.send(result.commands, now)
            if self.on_tick is not None:
                await self.on_tick(result)
            if (stop_when_done and self._finished(result)) or self._stop_requested:
                return False
            if self._tracking_ended(result):
                # A recording ended (or the tracker was closed): nothing will come back.
                self._tracker_ended = True
                return False
            if max_time_s is not None and now - t0 >= max_time_s:
                return True
            deadline += tick
            delay = deadline - loop.time()
            if delay < 0:  # behind schedule: do not try to catch up with a burst
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(delay)

    def request_stop(self) -> None:
        """End :meth:`run` after the current tick (tiles then go to safe hold).

        For an ``on_tick`` hook that decides the run is over (e.g. the last target of
        a cycle was reached with ``stop_when_done=False``).
        """
        self._stop_requested = True

    # ------------------------------------------------------------------ sending

    def changed_tiles(self, commands: CommandSet) -> list[TileIndex]:
        """Live tiles whose command differs from what they last accepted, row-major."""
        return self.sender.changed_tiles(commands)

    def check(self, commands: CommandSet) -> MaterialDecision:
        """The material check on ``commands`` against the tiles' current poses (no I/O)."""
        return self.sender.check(commands, self.geometry)

    async def send(self, commands: CommandSet, now: float) -> SendReport:
        """Send what changed in ``commands`` (:class:`~tilenet.coordinator.sending.Sender`)."""
        return await self.sender.send(commands, now, self.geometry)

    # ------------------------------------------------------------------ liveness and links

    async def _every(
        self, period_s: float | Callable[[], float], poll: Callable[[float], Awaitable[object]]
    ) -> None:
        """``poll(now)`` every ``period_s`` (a value, or a function giving it) until cancelled."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(period_s() if callable(period_s) else period_s)
            await poll(loop.time())

    def _poll_deadline(self) -> float:
        return asyncio.get_running_loop().time() + max(self.config.runtime.poll_s, 0.5)

    async def poll(self, now: float) -> dict[TileIndex, m.StateReport]:
        """Read every tile's state once (one cycle): declare silent or latched tiles dead,
        and revive dead ones that answer again (not latched). Each reply is applied
        as it arrives, so it never overwrites a newer PoseTaken."""
        got: dict[TileIndex, m.StateReport] = {}

        def reported(req: TileRequest[m.StateReport], outcome: Outcome[m.StateReport]) -> None:
            t = req.tile
            if isinstance(outcome, Timeout):
                if outcome.error is not None and t not in self.dead:
                    self.liveness.missed(t, now)
            elif isinstance(outcome, Nacked):
                self._refused(t, "GetState", outcome, now)
            else:
                got[t] = outcome
                self._reported(t, outcome, now)

        outcomes = await self.client.cycle(
            (rq.state(t) for t in self.liveness.addressable),
            deadline=self._poll_deadline(),
            on_outcome=reported,
        )
        self._note_deadline(outcomes.values(), "state poll", now)
        return got

    def _reported(self, t: TileIndex, rep: m.StateReport, now: float) -> None:
        self.poses[t] = (rep.delta, rep.phi, rep.r)
        if self.liveness.reported(t, rep, now):
            self.sender.forget(t)  # revived: what it was last told is unknown
        self.events.emit(
            EventKind.TILE_STATE,
            now,
            tile=list(t),
            pose=[rep.delta, rep.phi, rep.r],
            theta_target=list(rep.joint_target),
            theta_measured=list(rep.joint_measured),
            moving=rep.moving,
            mode=rep.mode.name,
            faults=rep.faults,
        )

    def link_period_s(self) -> float:
        """Seconds between link polls: ``link_poll_s``, stretched to the link budget."""
        floor = self.link_poll_s if self.link_poll_s is not None else 1.0
        n = len(self.liveness.addressable)
        return link_poll_period_s(n, floor_s=floor, baud=self.client.session.baud)

    async def poll_links(self, now: float) -> dict[GridLink, bool]:
        """Read every live tile's NeighbourReport once (one cycle) and update :attr:`dead_links`.

        See :meth:`Liveness.judge_links`. A silent tile is not judged here (the state
        poll does that): while a cut link is not yet declared down (link_timeout),
        frames routed over it are lost, and counting these misses too would give up
        on tiles that are fine. Returns the verdicts (True = usable) of the links
        reported.
        """
        tiles = [t for t in self.live_tiles if t not in self.liveness.never_seen]
        outcomes = await self.client.cycle(
            (rq.neighbours(t) for t in tiles), deadline=self._poll_deadline()
        )
        reports: dict[TileIndex, m.NeighbourReport] = {}
        for t, outcome in outcomes.items():
            if isinstance(outcome, Nacked):
                self._refused(t, "GetNeighbours", outcome, now)
            elif not isinstance(outcome, Timeout):
                reports[t] = outcome
        self._note_deadline(outcomes.values(), "link poll", now)
        return self.liveness.judge_links(reports, now)

    def _planning_around(self, blocked: Iterable[RegionId], now: float) -> None:
        """Emit that the controllers now plan around the dead tiles and links,
        with the regions that blocks (``blocked``)."""
        self.events.emit(
            EventKind.PLANNING_AROUND,
            now,
            dead=[list(t) for t in sorted(self.dead)],
            dead_links=[[list(a), list(b)] for a, b in sorted(self.dead_links)],
            blocked=sorted(str(r) for r in blocked),
        )

    def _refused(self, t: TileIndex, command: str, nack: Nacked, now: float) -> None:
        self.events.emit(
            EventKind.REFUSED,
            now,
            tile=list(t),
            command=command,
            code=nack.code.name,
            detail=nack.detail,
        )

    def _note_deadline(self, outcomes: Iterable[object], what: str, now: float) -> None:
        if any(isinstance(o, Timeout) and o.deadline_passed for o in outcomes):
            self.events.emit(
                EventKind.DEADLINE, now, what=what, deadline_s=max(self.config.runtime.poll_s, 0.5)
            )

    # ------------------------------------------------------------------ exit

    async def safe_hold(self) -> None:
        """Put every tile in safe hold (:func:`~tilenet.coordinator.lifecycle.safe_hold`);
        what each tile was told is then unknown."""
        await safe_hold(self.client, self.live_tiles, len(self.tiles), self.events)
        self.sender.forget()
