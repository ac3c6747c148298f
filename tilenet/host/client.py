"""ArrayClient: the host's view of a tile array, on top of a HostSession.

What a host program (the coordinator, the bring-up CLI, integration tests)
needs beyond request/response (:mod:`firmware_proto.session`):

* **enumeration and discovery** — :meth:`ArrayClient.enumerate` tells the USB
  tile it is the root (Enumerate, dst LOCAL) and waits for Assign to spread;
  :meth:`ArrayClient.discover` walks GetNeighbours breadth first from the root
  (one request per tile, each BFS level concurrently) until two walks agree,
  reads every tile's Info, and judges the links
  (:func:`tilenet.host.topology.build_topology`);
* **addressing by coordinate** — every command takes ``(row, col)``;
* **commands** — set pose (array frame), stage + commit, hold, stop, vibrate,
  emergency stop, resume, state, calibration, config, ping with round-trip time;
* **heartbeats** — :meth:`ArrayClient.heartbeat_loop` broadcasts Heartbeat every
  ``period_s`` (run it in your TaskGroup) and :meth:`ArrayClient.keepalive` wraps
  that in a context. The tiles' watchdog arms on the first heartbeat and latches
  safe hold if they stop; :meth:`resume` clears the latch.

Errors are the session's: :class:`~firmware_proto.session.Nacked` (with the
NackCode), :class:`~firmware_proto.session.ReplyTimeout`,
:class:`~firmware_proto.session.SessionClosed`. No timeouts below the retry
policy: wrap calls in ``asyncio.timeout()`` for a deadline. Time is read from
the running loop only.

Units: poses (δ rad, φ rad, r mm) in the **array** frame; joint angles rad;
times s; encoder zero in counts (0..16383).
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from collections.abc import AsyncIterator, Iterable, Mapping
from typing import Any

from firmware_proto import messages as m
from firmware_proto.addresses import (
    LOCAL,
    UNASSIGNED,
    is_tile_address,
    tile_address,
    tile_coord,
)
from firmware_proto.enums import ConfigKey
from firmware_proto.link import Link, open_link
from firmware_proto.session import HostSession, RetryPolicy, SessionError
from tilenet.host.topology import ArrayTopology, build_topology

__all__ = ["DEFAULT_RETRY", "ArrayClient", "Coord", "Pose"]

Coord = tuple[int, int]
Pose = tuple[float, float, float]

#: Retries as the spec says, but never a first timeout under 50 ms: a host's USB
#: stack and a loaded machine are slower than the wire figures.
DEFAULT_RETRY = RetryPolicy(min_timeout_s=0.05)


class ArrayClient:
    """Commands to a tile array by coordinate, through one :class:`HostSession`.

    ``root`` is the (row, col) the USB tile is given at enumeration, ``root_yaw``
    its mounting yaw (quarter turns) and ``grid`` the (rows, cols) expected (None:
    unknown, inferred from what answers). The client does not own the session.
    """

    def __init__(
        self,
        session: HostSession,
        *,
        root: Coord = (0, 0),
        root_yaw: int = 0,
        grid: tuple[int, int] | None = None,
    ) -> None:
        self.session = session
        self.root = root
        self.root_yaw = root_yaw
        self.grid = grid
        self.topology: ArrayTopology | None = None
        self._batch = 0

    @classmethod
    @contextlib.asynccontextmanager
    async def open(
        cls,
        url: str,
        *,
        root: Coord = (0, 0),
        root_yaw: int = 0,
        grid: tuple[int, int] | None = None,
        retry: RetryPolicy | None = None,
        first_seq: int | None = None,
        **link_options: Any,
    ) -> AsyncIterator[ArrayClient]:
        """Open the Link at ``url`` (:func:`firmware_proto.link.open_link`) and a client on it.

        ``first_seq`` goes to :class:`~firmware_proto.session.HostSession`: None (the
        default) starts at a random seq, so a program run right after another one
        does not hit the tiles' 2 s duplicate cache with the same (HOST, seq).
        Raises :class:`firmware_proto.link.LinkUnavailable` if the port cannot be opened.
        The link is closed on exit.
        """
        link: Link = await open_link(url, **link_options)
        try:
            async with HostSession(
                link, retry=retry or DEFAULT_RETRY, first_seq=first_seq
            ) as session:
                yield cls(session, root=root, root_yaw=root_yaw, grid=grid)
        except BaseExceptionGroup as group:
            # The session's TaskGroup (Python 3.11) wraps the caller's own error:
            # hand back the error itself when it is the only one.
            if len(group.exceptions) == 1:
                raise group.exceptions[0] from None
            raise
        finally:
            await link.close()

    # ------------------------------------------------------------------ addressing

    @staticmethod
    def address(tile: Coord) -> int:
        """Wire address of tile (row, col)."""
        return tile_address(*tile)

    def tiles(self) -> tuple[Coord, ...]:
        """Coordinates found by the last :meth:`discover` (row-major)."""
        if self.topology is None:
            raise SessionError("no topology yet: call enumerate() and discover() first")
        return self.topology.coords

    # ------------------------------------------------------------------ enumeration

    async def enumerate(self, *, settle_s: float = 0.2) -> m.Ack:
        """Make the USB tile the root at :attr:`root`; wait ``settle_s`` s for Assign to spread."""
        rows, cols = self.grid or (0, 0)
        ack = await self.session.command(
            m.Enumerate(self.root[0], self.root[1], self.root_yaw, rows, cols), dst=LOCAL
        )
        self.session.root = tile_address(*self.root)
        if settle_s > 0:
            await asyncio.sleep(settle_s)
        return ack

    async def discover(
        self, *, settle_s: float = 0.2, attempts: int = 10, concurrency: int = 16
    ) -> ArrayTopology:
        """Walk GetNeighbours from the root until two walks agree; read Info; judge links.

        ``settle_s`` s pass between walks. A walk in which some tile hears a
        neighbour on an up link but does not know its address yet (it learns it
        from the neighbour's next NeighbourPose) is not final either: at most
        ``attempts`` walks. ``concurrency`` bounds requests in flight.
        Raises :class:`SessionError` if the root itself does not answer.
        """
        previous: dict[Coord, tuple[int, ...]] | None = None
        reports: dict[Coord, m.NeighbourReport] = {}
        unreachable: tuple[int, ...] = ()
        for i in range(max(1, attempts)):
            if i:
                await asyncio.sleep(settle_s)
            reports, unreachable = await self._walk(concurrency)
            shape = {rc: (rep.yaw, *rep.neighbour, *rep.link_up) for rc, rep in reports.items()}
            if shape == previous and not _still_learning(reports):
                break
            previous = shape
        infos = await self._gather(
            list(reports), lambda rc: self.info(rc), concurrency, swallow=True
        )
        topo = build_topology(
            self.root,
            reports,
            {rc: v for rc, v in infos.items() if v is not None},
            grid=self.grid,
            unreachable=unreachable,
        )
        self.topology = topo
        return topo

    async def _walk(
        self, concurrency: int
    ) -> tuple[dict[Coord, m.NeighbourReport], tuple[int, ...]]:
        reports: dict[Coord, m.NeighbourReport] = {}
        unreachable: set[int] = set()
        asked: set[Coord] = {self.root}
        frontier = [self.root]
        while frontier:
            got = await self._gather(
                frontier,
                lambda rc: self.session.call(
                    m.GetNeighbours(), dst=tile_address(*rc), expect=m.NeighbourReport
                ),
                concurrency,
                swallow=True,
            )
            if self.root in frontier and got.get(self.root) is None:
                # The root must answer: ask once more and let its error through.
                await self.session.call(
                    m.GetNeighbours(), dst=tile_address(*self.root), expect=m.NeighbourReport
                )
            nxt: list[Coord] = []
            for rc in frontier:
                rep = got.get(rc)
                if rep is None:
                    unreachable.add(tile_address(*rc))
                    continue
                reports[rc] = rep
                for addr in rep.neighbour:
                    if is_tile_address(addr):
                        nb = tile_coord(addr)
                        if nb not in asked:
                            asked.add(nb)
                            nxt.append(nb)
            frontier = nxt
        return reports, tuple(sorted(unreachable - {tile_address(*rc) for rc in reports}))

    @staticmethod
    async def _gather(
        coords: Iterable[Coord],
        call: Any,
        concurrency: int,
        *,
        swallow: bool,
    ) -> dict[Coord, Any]:
        """Run ``call(rc)`` for each coordinate, at most ``concurrency`` at once.

        With ``swallow`` a SessionError gives None for that tile instead of raising.
        """
        limit = asyncio.Semaphore(max(1, concurrency))
        out: dict[Coord, Any] = {}

        async def one(rc: Coord) -> None:
            async with limit:
                try:
                    out[rc] = await call(rc)
                except SessionError:
                    if not swallow:
                        raise
                    out[rc] = None

        async with asyncio.TaskGroup() as tg:
            for rc in coords:
                tg.create_task(one(rc))
        return out

    # ------------------------------------------------------------------ queries

    async def ping(self, tile: Coord, nonce: int | None = None) -> tuple[m.Pong, float]:
        """Ping ``tile``; returns (Pong, round-trip time in loop seconds, retries included).

        ``nonce`` (u32) defaults to a random one; the session only accepts a Pong
        that echoes it.
        """
        if nonce is None:
            nonce = secrets.randbelow(0x1_0000_0000)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        pong = await self.session.call(m.Ping(nonce), dst=tile_address(*tile), expect=m.Pong)
        return pong, loop.time() - t0

    async def info(self, tile: Coord) -> m.Info:
        return await self.session.call(m.GetInfo(), dst=tile_address(*tile), expect=m.Info)

    async def state(self, tile: Coord) -> m.StateReport:
        """The tile's StateReport (pose array frame, joints rad, mode, counters)."""
        return await self.session.call(m.GetState(), dst=tile_address(*tile), expect=m.StateReport)

    async def states(
        self, tiles: Iterable[Coord], *, concurrency: int = 16
    ) -> dict[Coord, m.StateReport]:
        """StateReports of many tiles (concurrently); raises the first SessionError."""
        return await self._gather(tiles, self.state, concurrency, swallow=False)

    async def neighbours(self, tile: Coord) -> m.NeighbourReport:
        return await self.session.call(
            m.GetNeighbours(), dst=tile_address(*tile), expect=m.NeighbourReport
        )

    async def get_config(self, tile: Coord, key: ConfigKey) -> float:
        reply = await self.session.call(
            m.GetConfig(key), dst=tile_address(*tile), expect=m.ConfigValue
        )
        return reply.value

    async def set_config(self, tile: Coord, key: ConfigKey, value: float) -> float:
        """Set a runtime variable; returns the value the tile took (Nacked BAD_VALUE if refused)."""
        reply = await self.session.call(
            m.SetConfig(key, value), dst=tile_address(*tile), expect=m.ConfigValue
        )
        return reply.value

    # ------------------------------------------------------------------ motion

    async def set_pose(self, tile: Coord, pose: Pose, *, saturate: bool = False) -> m.PoseTaken:
        """Move ``tile`` to ``pose`` (δ rad, φ rad, r mm; array frame). Returns the pose taken.

        Raises Nacked (UNREACHABLE_POSE, STRAIN_LIMIT, LATCHED, ...) if refused.
        """
        return await self.session.call(
            m.SetPose(*pose, saturate=saturate), dst=tile_address(*tile), expect=m.PoseTaken
        )

    async def set_joint_angles(self, tile: Coord, theta: tuple[float, float, float]) -> m.Ack:
        """Move to joint angles θ₁..θ₃ (rad); Nacked JOINT_LIMIT outside the tile's limits."""
        return await self.session.command(m.SetJointAngles(theta), dst=tile_address(*tile))

    async def stage(
        self,
        poses: Mapping[Coord, Pose],
        *,
        batch: int | None = None,
        saturate: bool = False,
        concurrency: int = 16,
    ) -> tuple[int, dict[Coord, m.PoseTaken]]:
        """StagePose on every tile of ``poses`` (concurrently); returns (batch, poses taken).

        Raises the first Nacked: a batch is all or nothing for the caller (stage
        again, or commit anyway: tiles that did not stage ignore the Commit).
        """
        if batch is None:
            self._batch = (self._batch + 1) & 0xFFFF
            batch = self._batch

        async def one(rc: Coord) -> m.PoseTaken:
            return await self.session.call(
                m.StagePose(*poses[rc], saturate=saturate, batch=batch),
                dst=tile_address(*rc),
                expect=m.PoseTaken,
            )

        taken = await self._gather(poses, one, concurrency, swallow=False)
        return batch, taken

    async def commit(self, batch: int, *, start_delay_us: int = 20_000) -> m.Message:
        """Broadcast Commit: every tile with ``batch`` staged starts together after the delay."""
        return await self.session.broadcast(m.Commit(batch, start_delay_us))

    async def hold(self, tile: Coord) -> m.Ack:
        """Safe hold: hold the measured angles (not latched)."""
        return await self.session.command(m.Hold(), dst=tile_address(*tile))

    async def stop(self, tile: Coord) -> m.Ack:
        """Decelerate at acc_max and hold (not latched)."""
        return await self.session.command(m.Stop(), dst=tile_address(*tile))

    async def vibrate(self, tile: Coord, amplitude: float = 10.0, frequency: float = 10.0) -> m.Ack:
        """r oscillation of ``amplitude`` mm at ``frequency`` Hz; amplitude 0 stops it."""
        return await self.session.command(m.Vibrate(amplitude, frequency), dst=tile_address(*tile))

    async def estop(self, tile: Coord | None = None) -> m.Ack | m.Message:
        """Emergency stop (latched) one tile, or every tile by broadcast when ``tile`` is None."""
        if tile is None:
            return await self.session.broadcast(m.EmergencyStop())
        return await self.session.command(m.EmergencyStop(), dst=tile_address(*tile))

    async def resume(self, tile: Coord) -> m.Ack:
        """Clear the emergency-stop and watchdog latches."""
        return await self.session.command(m.Resume(), dst=tile_address(*tile))

    # ------------------------------------------------------------------ calibration

    async def calibration(self, tile: Coord) -> m.Calibration:
        return await self.session.call(
            m.GetCalibration(), dst=tile_address(*tile), expect=m.Calibration
        )

    async def set_calibration(
        self,
        tile: Coord,
        zero: tuple[int, int, int],
        reversed_: tuple[bool, bool, bool] = (False, False, False),
    ) -> m.Ack:
        """Store encoder zero counts (0..16383) and directions; the tile persists them."""
        return await self.session.command(
            m.SetCalibration(zero, reversed_), dst=tile_address(*tile)
        )

    # ------------------------------------------------------------------ heartbeats

    async def heartbeat(self) -> m.Message:
        """One broadcast Heartbeat (arms every tile's watchdog the first time)."""
        return await self.session.broadcast(m.Heartbeat())

    async def heartbeat_loop(self, period_s: float = 0.1) -> None:
        """Broadcast Heartbeat every ``period_s`` s until cancelled (run it in a TaskGroup).

        Scheduled by absolute deadlines on the loop clock, so a slow send does not
        make the period drift. Keep ``period_s`` well under the tiles' heartbeat
        timeout (default 0.5 s).
        """
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0 s, got {period_s}")
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        while True:
            await self.heartbeat()
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * period_s - loop.time()))

    @contextlib.asynccontextmanager
    async def keepalive(self, period_s: float = 0.1) -> AsyncIterator[None]:
        """Heartbeats every ``period_s`` s while the block runs (owned by a TaskGroup)."""
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(self.heartbeat_loop(period_s), name="heartbeats")
            try:
                yield
            finally:
                task.cancel()

    async def broadcast(self, body: m.Body) -> m.Message:
        """Send ``body`` to every tile (never answered)."""
        return await self.session.broadcast(body)


def _still_learning(reports: Mapping[Coord, m.NeighbourReport]) -> bool:
    """Some up link's far end is not known by address yet (enumeration still spreading)."""
    return any(
        up and addr == UNASSIGNED
        for rep in reports.values()
        for up, addr in zip(rep.link_up, rep.neighbour, strict=True)
    )
