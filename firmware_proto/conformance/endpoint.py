"""The endpoint under test, as the cases see it: a HostSession plus what discovery learned.

:func:`open_endpoint` opens the Link named by the suite's URL, enumerates the
array from the host's side (Enumerate to the USB tile), discovers the topology
with GetNeighbours and reads every tile's Info. :class:`Endpoint` then gives the
cases short, typed helpers (state, config, pose, wait-until) and keeps track of
what each case touched so :meth:`Endpoint.restore` can put it back: latches
cleared (Resume), links re-enabled, tiles at the neutral pose and at rest.

Only the wire is used: nothing here imports the tile agent or the simulator
(``sim://`` URLs reach the simulator through the ``firmware_proto.links`` registry).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import re
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from firmware_proto import messages as m
from firmware_proto.addresses import LOCAL, UNASSIGNED, tile_address
from firmware_proto.conformance.topology import Topology, manhattan
from firmware_proto.contract import requests
from firmware_proto.enums import Capability, ConfigKey, NackCode
from firmware_proto.header import Flags
from firmware_proto.link.base import Link
from firmware_proto.link.registry import open_link, scheme_of, split_realtime
from firmware_proto.messages import ENCODER_COUNTS
from firmware_proto.messages.common import NEUTRAL_POSE
from firmware_proto.session import HostSession, Nacked, ReplyTimeout, RetryPolicy, SessionError

__all__ = [
    "COUNT_RAD",
    "NEUTRAL",
    "REST_TOL_RAD",
    "Endpoint",
    "EndpointSetupError",
    "LinkOpener",
    "SuiteOptions",
    "at_rest",
    "joint_error",
    "open_endpoint",
    "split_realtime",
    "unsolicited_reporters",
]

#: One encoder count, rad (AS5048A: 2π / 16384).
COUNT_RAD: float = 2 * math.pi / ENCODER_COUNTS
#: The neutral pose (δ rad, φ rad, r mm), array frame (the catalogue's NEUTRAL_POSE).
NEUTRAL = NEUTRAL_POSE

#: Least first reply timeout of the set-up's requests, s (not judged; see Endpoint.prepare).
SETUP_MIN_TIMEOUT_S = 0.25

#: Joint tolerance of "at its target": 2 encoder counts, rad.
REST_TOL_RAD: float = 2 * COUNT_RAD


def joint_error(report: m.StateReport) -> float:
    """Largest |θ_measured − θ_target| over the legs, rad."""
    return max(abs(a - b) for a, b in zip(report.joint_measured, report.joint_target, strict=True))


def at_rest(report: m.StateReport) -> bool:
    """Not moving and every leg within :data:`REST_TOL_RAD` of its target."""
    return not report.moving and joint_error(report) <= REST_TOL_RAD


#: An async callable returning an open Link (for endpoints not named by a URL).
LinkOpener = Callable[[], Awaitable[Link]]


class EndpointSetupError(Exception):
    """The endpoint could not be brought to a state the cases can start from."""


def _grid_of_sim_url(url: str) -> tuple[int, int] | None:
    match = re.match(r"^sim://([0-9]+)[xX]([0-9]+)", url, flags=re.IGNORECASE)
    return (int(match.group(1)), int(match.group(2))) if match else None


@dataclass(frozen=True)
class SuiteOptions:
    """How to reach and judge the endpoint.

    ``url``: device path, ``serial://``, ``socket://host:port`` or ``sim://RxC``
    (``?realtime=1`` runs a sim endpoint on the wall clock). ``reply_timeout_s``:
    first reply timeout, s (None: the spec's ack timeout, floored at 50 ms).
    ``baud``: UART rate for serial URLs (meaningless on USB CDC). ``root``: the
    (row, col, yaw) the USB tile is told at enumeration. ``grid``: (rows, cols) if
    known (taken from a ``sim://`` URL). ``time_scale`` multiplies every case's
    time bound (slow hardware). ``quiet_s``: how long "no reply" is watched, s.
    ``link_options`` go to the link factory; ``opener`` replaces ``url`` for
    endpoints that are not in the registry (tests).
    """

    url: str
    reply_timeout_s: float | None = None
    baud: int | None = None
    root: tuple[int, int, int] = (0, 0, 0)
    grid: tuple[int, int] | None = None
    time_scale: float = 1.0
    quiet_s: float = 0.3
    link_options: Mapping[str, Any] = field(default_factory=dict)
    opener: LinkOpener | None = None

    @property
    def realtime(self) -> bool:
        """True if the endpoint must be run on the wall clock (anything but plain ``sim://``)."""
        return self.opener is not None or split_realtime(self.url)[1]

    @property
    def expected_grid(self) -> tuple[int, int] | None:
        return self.grid or _grid_of_sim_url(self.url)


async def _open(options: SuiteOptions) -> Link:
    if options.opener is not None:
        return await options.opener()
    url, _ = split_realtime(options.url)
    link_options = dict(options.link_options)
    if options.baud is not None and scheme_of(url) in (None, "serial"):
        link_options.setdefault("baudrate", options.baud)
    return await open_link(url, **link_options)


class Endpoint:
    """The endpoint under test (see the module docstring). Cases receive one of these."""

    def __init__(self, session: HostSession, options: SuiteOptions) -> None:
        self.session = session
        self.options = options
        self.topology = Topology(tile_address(*options.root[:2]), {})
        self.infos: dict[int, m.Info] = {}
        self._config: dict[tuple[int, ConfigKey], float] = {}
        self._dirty: set[int] = set()
        self._disabled: list[tuple[int, int]] = []
        #: Tiles that sent the host an unsolicited NeighbourReport during setup.
        self.setup_reporters: set[int] = set()
        #: (rows, cols) learned at set-up (:meth:`prepare`) and told the tiles in every
        #: later Enumerate; None until then (Enumerate then says 0 × 0, unknown).
        self.shape: tuple[int, int] | None = None

    # -- identity --------------------------------------------------------------------------
    @property
    def root(self) -> int:
        """Address of the tile the host is attached to."""
        return self.topology.root

    @property
    def tiles(self) -> tuple[int, ...]:
        return self.topology.tiles

    @property
    def loop_time(self) -> float:
        return asyncio.get_running_loop().time()

    def has_capability(self, tile: int, capability: int) -> bool:
        info = self.infos.get(tile)
        return info is not None and bool(info.capabilities & capability)

    # -- plain requests -------------------------------------------------------------------
    async def state(self, tile: int) -> m.StateReport:
        return await self.session.call(m.GetState(), dst=tile, expect=m.StateReport)

    async def info(self, tile: int) -> m.Info:
        info = await self.session.call(m.GetInfo(), dst=tile, expect=m.Info)
        self.infos[tile] = info
        return info

    async def config(self, tile: int, key: ConfigKey) -> float:
        """A configuration value of ``tile`` (cached; units in CONFIG_SPECS)."""
        cached = self._config.get((tile, key))
        if cached is None:
            reply = await self.session.call(m.GetConfig(key), dst=tile, expect=m.ConfigValue)
            cached = self._config[(tile, key)] = reply.value
        return cached

    async def set_config(self, tile: int, key: ConfigKey, value: float) -> float:
        """SetConfig ``key`` = ``value`` on ``tile``; the value it took (the cache follows)."""
        reply = await self.session.call(m.SetConfig(key, value), dst=tile, expect=m.ConfigValue)
        self._config[(tile, key)] = reply.value
        return reply.value

    async def command(self, tile: int, body: m.Body) -> m.Ack:
        """Send a command with ACK_REQUESTED and return the Ack (Nacked raised)."""
        if body.TYPE in _MOTION_TYPES:
            self._dirty.add(tile)
        return await self.session.command(body, dst=tile)

    async def set_pose(
        self, tile: int, pose: tuple[float, float, float], *, saturate: bool = False
    ) -> m.PoseTaken:
        """SetPose (δ rad, φ rad, r mm; array frame); returns the PoseTaken (Nacked raised)."""
        self._dirty.add(tile)
        return await self.session.call(
            m.SetPose(*pose, saturate=saturate), dst=tile, expect=m.PoseTaken
        )

    def touched(self, tile: int) -> None:
        """Mark ``tile`` for restoration after the case (moved, latched, ...)."""
        self._dirty.add(tile)

    def link_disabled(self, tile: int, port: int) -> None:
        """Record that ``tile``'s physical ``port`` was disabled (re-enabled by restore)."""
        if (tile, port) not in self._disabled:
            self._disabled.append((tile, port))
        self._dirty.add(tile)

    # -- waiting ----------------------------------------------------------------------------
    async def quiet(self, seconds: float | None = None) -> None:
        """Let ``seconds`` (default ``options.quiet_s``) of loop time pass."""
        await asyncio.sleep(self.options.quiet_s if seconds is None else seconds)

    async def wait_state(
        self,
        tile: int,
        predicate: Callable[[m.StateReport], bool],
        *,
        within_s: float,
        poll_s: float = 0.02,
    ) -> tuple[m.StateReport, bool]:
        """Poll GetState until ``predicate`` holds or ``within_s`` s pass.

        Returns (last report, whether the predicate held). The caller's
        ``asyncio.timeout`` bounds the whole case; this bounds one wait.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + within_s
        while True:
            report = await self.state(tile)
            if predicate(report):
                return report, True
            if loop.time() >= deadline:
                return report, False
            await asyncio.sleep(min(poll_s, max(0.0, deadline - loop.time())))

    async def settle(self, tile: int, *, within_s: float = 10.0) -> m.StateReport:
        """Wait until ``tile`` is at rest at its joint targets (:func:`at_rest`).

        Raises EndpointSetupError if it is not within ``within_s`` s. "Not moving"
        alone is not enough: a tile may report the previous tick's state right
        after accepting a move.
        """
        report, ok = await self.wait_state(tile, at_rest, within_s=within_s)
        if not ok:
            raise EndpointSetupError(
                f"tile 0x{tile:04x} not at rest after {within_s} s: moving={report.moving}, "
                f"θ={report.joint_measured}, target {report.joint_target}"
            )
        return report

    # -- setup and restoration ----------------------------------------------------------------
    async def enumerate(self) -> m.Ack:
        """Enumerate from the USB tile under a fresh epoch: it becomes ``options.root``;
        every other tile takes a new assignment and reports it (§7.4.4)."""
        row, col, yaw = self.options.root
        rows, cols = self.shape or (0, 0)
        body = m.Enumerate(row, col, yaw, rows, cols, epoch=self.session.new_epoch())
        ack = await self.session.command(body, dst=LOCAL)
        self.session.root = tile_address(row, col)
        return ack

    async def discover(self, *, settle_s: float = 0.2, attempts: int = 20) -> Topology:
        """Walk GetNeighbours from the root until two complete walks agree; store it.

        A walk is complete when every port a tile reports up names its neighbour:
        right after Enumerate, Assign is still spreading and far tiles are unknown.
        """
        previous: dict[int, tuple[int, ...]] | None = None
        topology = self.topology
        for _ in range(attempts):
            await asyncio.sleep(settle_s)
            topology = await self._walk()
            shape = {a: r.neighbour for a, r in topology.reports.items()}
            complete = all(
                addr != UNASSIGNED
                for r in topology.reports.values()
                for up, addr in zip(r.link_up, r.neighbour, strict=True)
                if up
            )
            if complete and shape == previous:
                break
            previous = shape
        self.topology = topology
        self.infos = {}
        for tile in topology.tiles:
            await self.info(tile)
        return topology

    async def _walk(self) -> Topology:
        root = tile_address(*self.options.root[:2])
        reports: dict[int, m.NeighbourReport] = {}
        frontier = [root]
        while frontier:
            tile = frontier.pop(0)
            if tile in reports:
                continue
            try:
                report = await self.session.call(
                    m.GetNeighbours(), dst=tile, expect=m.NeighbourReport
                )
            except SessionError:
                if tile == root:
                    raise
                continue  # reported by a neighbour but not reachable (yet)
            reports[tile] = report
            probe = Topology(root, {tile: report})
            frontier.extend(a for a in probe.neighbours(tile).values() if a not in reports)
        return Topology(root, reports)

    async def _wait_link_up(self, tile: int, port: int, within_s: float = 5.0) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + within_s
        while True:
            report = await self.session.call(m.GetNeighbours(), dst=tile, expect=m.NeighbourReport)
            if report.link_up[port]:
                return
            if loop.time() >= deadline:
                raise EndpointSetupError(
                    f"tile 0x{tile:04x} port {port} not up {within_s} s after re-enabling"
                )
            await asyncio.sleep(0.05)

    async def prepare(self) -> Topology:
        """Bring the endpoint from any state to the one every case starts from.

        A bench firmware is not power-cycled between runs: it may be enumerated by
        an earlier host, latched (watchdog or emergency stop), streaming, moving.
        So: a broadcast Resume (clears both latches and disarms the watchdog, §8.3);
        Enumerate under a fresh epoch telling no size, discover the array and learn
        its shape (checked against ``options.expected_grid`` if one was given);
        Enumerate again, now telling that shape, so every tile caps its stream
        rate for the real array size (§1.3), and discover again (the same tiles);
        then every tile is restored as after a case (Resume, StreamState(0),
        neutral pose, at rest). Raises EndpointSetupError if any step fails.
        Set-up is not judged: its requests wait at least SETUP_MIN_TIMEOUT_S for
        each reply (a loaded host, a slow USB stack), the cases the suite's policy.
        """
        core = self.session.core
        judged, core.retry = (
            core.retry,
            dataclasses.replace(
                core.retry, min_timeout_s=max(core.retry.min_timeout_s, SETUP_MIN_TIMEOUT_S)
            ),
        )
        try:
            return await self._prepare()
        finally:
            core.retry = judged

    async def _prepare(self) -> Topology:
        self.shape = None
        await self.session.broadcast(m.Resume())
        found = await self._enumerate_and_discover()
        grid = self.options.expected_grid
        if grid is not None and found.shape != grid:
            raise EndpointSetupError(
                f"expected a {grid[0]}×{grid[1]} array, enumeration found "
                f"{found.shape[0]}×{found.shape[1]} ({len(found)} tiles: {list(found.coords)})"
            )
        self.shape = found.shape
        topology = await self._enumerate_and_discover()
        if topology.coords != found.coords:
            raise EndpointSetupError(
                f"re-enumerated as {self.shape[0]}×{self.shape[1]}, the tiles found changed: "
                f"{list(found.coords)} then {list(topology.coords)}"
            )
        self._dirty = set(topology.tiles)
        await self.restore()
        return topology

    async def _enumerate_and_discover(self) -> Topology:
        with self.session.capture() as seen:
            await self.enumerate()
            topology = await self.discover()
        self.setup_reporters = unsolicited_reporters(seen)
        return topology

    async def _re_enable(self, tile: int, port: int) -> bool:
        """LinkDisable(port, disabled=False) to ``tile``: False if ``tile`` did not answer
        (no reply, or a forwarder's NO_ROUTE / HOP_LIMIT: it may or may not have got it;
        re-enabling twice is harmless)."""
        try:
            await self.session.command(m.LinkDisable(port, disabled=False), dst=tile)
        except ReplyTimeout:
            return False
        except Nacked as exc:
            if exc.reply.src == tile or exc.code not in _FORWARDER_CODES:
                raise
            return False
        return True

    async def restore(self) -> None:
        """Undo what the last case did: links, latches, motion; re-enumerate if asked."""
        session = self.session
        disabled, self._disabled = self._disabled, []
        # Farthest from the root first, reached by the detour the host used while the
        # link was down. Its Ack may be lost: re-enabled, it routes the Ack over the
        # link whose near end is still disabled. A forwarder may also refuse it
        # NO_ROUTE while the destination gets it anyway (an endpoint that sends frames
        # back where they came from does that). Re-enabling is judged below, by link_up.
        # One its tile did not answer may not have arrived (its route crossed a link
        # still cut): it is sent once more after the others, over the links they
        # re-enabled.
        order = sorted(disabled, key=lambda tp: -manhattan(self.root, tp[0]))
        unanswered = [tp for tp in order if not await self._re_enable(*tp)]
        for tile, port in unanswered:
            if not await self._re_enable(tile, port):
                raise EndpointSetupError(
                    f"LinkDisable(port {port}, disabled=False) to 0x{tile:04x} never answered"
                )
        for tile, port in disabled:
            await self._wait_link_up(tile, port)
        dirty, self._dirty = sorted(self._dirty), set()
        for tile in dirty:
            await session.command(m.Resume(), dst=tile)
            if self.has_capability(tile, Capability.STREAM_STATE):
                await session.command(m.StreamState(0.0), dst=tile)
        for tile in dirty:
            await self.set_pose(tile, NEUTRAL)
        for tile in dirty:
            await self.settle(tile)
        self._dirty.clear()
        session.drain_unsolicited()


#: Nack codes a forwarder on the way (not the destination) sends.
_FORWARDER_CODES = frozenset({NackCode.NO_ROUTE, NackCode.HOP_LIMIT})

#: Requests after which a tile must be restored: the motion commands (their
#: CONTRACT) and the stops and latches and the watchdog's arming Heartbeat.
_MOTION_TYPES = frozenset(
    {cls.TYPE for cls in requests() if cls.CONTRACT.motion}
    | {m.Hold.TYPE, m.Stop.TYPE, m.EmergencyStop.TYPE, m.Heartbeat.TYPE}
)


def unsolicited_reporters(frames: list[m.Message]) -> set[int]:
    """Sources of the NeighbourReports among ``frames`` that answered no request."""
    return {
        f.src
        for f in frames
        if isinstance(f.body, m.NeighbourReport) and not f.flags & Flags.RESPONSE
    }


@contextlib.asynccontextmanager
async def open_endpoint(options: SuiteOptions) -> AsyncIterator[Endpoint]:
    """Open the endpoint and bring it to the known state (:meth:`Endpoint.prepare`);
    close its link on exit.

    Raises :class:`EndpointSetupError` (cause chained) if any step fails.
    """
    try:
        link = await _open(options)
    except Exception as exc:
        raise EndpointSetupError(f"cannot open {options.url}: {exc}") from exc
    retry = RetryPolicy(first_timeout_s=options.reply_timeout_s, min_timeout_s=0.05)
    try:
        async with HostSession(link, retry=retry) as session:
            endpoint = Endpoint(session, options)
            try:
                await endpoint.prepare()
            except SessionError as exc:
                raise EndpointSetupError(f"set-up of {options.url} failed: {exc}") from exc
            yield endpoint
    finally:
        await link.close()
