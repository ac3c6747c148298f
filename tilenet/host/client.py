"""ArrayClient: the host's view of a tile array, on top of a HostSession.

What a host program (the coordinator, the bring-up CLI, integration tests)
needs beyond request/response (:mod:`firmware_proto.session`):

* **enumeration and discovery** — :meth:`ArrayClient.enumerate` tells the USB
  tile it is the root (Enumerate, dst LOCAL) and waits for Assign to spread;
  :meth:`ArrayClient.discover` walks GetNeighbours breadth first from the root
  (one request per tile, each BFS level as one cycle) until two walks agree,
  reads every tile's Info, and judges the links
  (:func:`tilenet.host.topology.build_topology`);
* **addressing by coordinate** — every command takes ``(row, col)``;
* **cycles** — :meth:`ArrayClient.cycle` sends a batch of requests built as
  plain values (:mod:`tilenet.host.requests`) concurrently and gives one outcome
  per tile (reply, :class:`~firmware_proto.session.Nacked` or
  :class:`~tilenet.host.requests.Timeout`), never raising for one tile's failure;
* **commands** — set pose (array frame), stage + commit, hold, stop, vibrate,
  emergency stop, resume, state, calibration, config, ping with round-trip time:
  one request each, raising on failure;
* **heartbeats** — :meth:`ArrayClient.keepalive` runs the session's one
  heartbeat loop (:meth:`HostSession.keep_alive`) while a block runs. The tiles'
  watchdog arms on the first heartbeat and latches safe hold if they stop;
  :meth:`resume` clears the latch.

Errors of the single-request methods are the session's:
:class:`~firmware_proto.session.Nacked` (with the NackCode),
:class:`~firmware_proto.session.ReplyTimeout`,
:class:`~firmware_proto.session.SessionClosed`. No timeouts below the retry
policy: wrap calls in ``asyncio.timeout()``, or give a cycle a ``deadline``.
Time is read from the running loop only.

Units: poses (δ rad, φ rad, r mm) in the **array** frame; joint angles rad;
times s; encoder zero in counts (0..16383).
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from collections.abc import AsyncIterator, Callable, Iterable, Mapping
from typing import Any, TypeVar, cast

from firmware_proto import messages as m
from firmware_proto.addresses import (
    LOCAL,
    UNASSIGNED,
    is_tile_address,
    tile_address,
    tile_coord,
)
from firmware_proto.enums import ConfigKey, Fault
from firmware_proto.link import Link, open_link
from firmware_proto.session import (
    HostSession,
    Nacked,
    ReplyTimeout,
    RetryPolicy,
    SessionError,
    UnexpectedReply,
    expect_body,
)
from tilenet.aliases import Pose, TileIndex
from tilenet.host import requests as rq
from tilenet.host.requests import Outcome, TileRequest, Timeout, reply_or_raise
from tilenet.host.topology import ArrayTopology, build_topology

__all__ = ["DEFAULT_RETRY", "ArrayClient"]

B = TypeVar("B", bound=m.Body)

#: Retries as the spec says, but never a first timeout under 50 ms: a host's USB
#: stack and a loaded machine are slower than the wire figures.
DEFAULT_RETRY = RetryPolicy(min_timeout_s=0.05)


class ArrayClient:
    """Commands to a tile array by coordinate, through one :class:`HostSession`.

    ``root`` is the (row, col) the USB tile is given at enumeration, ``root_yaw``
    its mounting yaw (quarter turns) and ``grid`` the (rows, cols) expected (None:
    unknown, inferred from what answers) — discovery is judged against it, it is
    never sent to the tiles (:meth:`enumerate`). The client does not own the session.
    """

    def __init__(
        self,
        session: HostSession,
        *,
        root: TileIndex = (0, 0),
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
        root: TileIndex = (0, 0),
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
    def address(tile: TileIndex) -> int:
        """Wire address of tile (row, col)."""
        return tile_address(*tile)

    def tiles(self) -> tuple[TileIndex, ...]:
        """Coordinates found by the last :meth:`discover` (row-major)."""
        if self.topology is None:
            raise SessionError("no topology yet: call enumerate() and discover() first")
        return self.topology.coords

    # ------------------------------------------------------------------ requests

    async def request(self, req: TileRequest[B]) -> B:
        """Send one request and return its reply.

        Raises :class:`Nacked`, :class:`ReplyTimeout`, :class:`UnexpectedReply`,
        :class:`SessionClosed`.
        """
        dst = tile_address(*req.tile)
        if req.expect is m.Ack:  # a command: sent with ACK_REQUESTED
            return cast(B, await self.session.command(req.body, dst=dst))
        return await self.session.call(req.body, dst=dst, expect=req.expect)

    async def cycle(
        self,
        requests: Iterable[TileRequest[B]],
        *,
        deadline: float | None = None,
        concurrency: int | None = None,
        on_outcome: Callable[[TileRequest[B], Outcome[B]], None] | None = None,
    ) -> dict[TileIndex, Outcome[B]]:
        """Send every request of the batch concurrently; one outcome per tile, in request order.

        The outcome is the reply, the :class:`Nacked` refusal or a :class:`Timeout`
        (no usable answer) — one tile's failure is never raised. ``deadline`` (loop
        time, s; None: none) cuts the cycle short: tiles still waiting then get
        ``Timeout(None)``. ``concurrency`` bounds the requests in flight (None: all
        at once). ``on_outcome(request, outcome)`` (optional) is called as each
        outcome arrives (those cut short by the deadline at the end), for a caller
        whose view of the array must follow the replies in the order they come
        (a state poll's reply must not overwrite a newer PoseTaken). At most one
        request per tile (ValueError otherwise). Raises :class:`SessionClosed` if
        the link fails underneath.
        """
        batch = list(requests)
        tiles = [req.tile for req in batch]
        if len(set(tiles)) != len(tiles):
            raise ValueError(f"a cycle takes one request per tile, got tiles {tiles}")
        got: dict[TileIndex, Outcome[B]] = {}
        limit = asyncio.Semaphore(concurrency) if concurrency is not None else None

        async def one(req: TileRequest[B]) -> None:
            async with limit if limit is not None else contextlib.nullcontext():
                outcome = await self._outcome(req)
            got[req.tile] = outcome
            if on_outcome is not None:
                on_outcome(req, outcome)

        try:
            async with asyncio.timeout_at(deadline), asyncio.TaskGroup() as tg:
                for req in batch:
                    tg.create_task(one(req))
        except TimeoutError:
            pass
        except ExceptionGroup as group:
            # The link failed under every request alike: hand back the error itself.
            if all(isinstance(e, SessionError) for e in group.exceptions):
                raise group.exceptions[0] from None
            raise
        for req in batch:
            if req.tile not in got:
                got[req.tile] = cut = Timeout()
                if on_outcome is not None:
                    on_outcome(req, cut)
        return {t: got[t] for t in tiles}

    async def _outcome(self, req: TileRequest[B]) -> Outcome[B]:
        """One request's outcome: the reply, the refusal, or a Timeout (never raised)."""
        try:
            return await self.request(req)
        except Nacked as exc:
            return exc
        except (ReplyTimeout, UnexpectedReply) as exc:
            return Timeout(exc)

    async def _replies(
        self, requests: Iterable[TileRequest[B]], concurrency: int
    ) -> dict[TileIndex, B]:
        """A cycle's replies; raises the first failure (in request order)."""
        outcomes = await self.cycle(requests, concurrency=concurrency)
        return {t: reply_or_raise(o) for t, o in outcomes.items()}

    # ------------------------------------------------------------------ enumeration

    async def enumerate(self, *, settle_s: float = 0.2) -> m.Ack:
        """Make the USB tile the root at :attr:`root`; wait ``settle_s`` s for Assign to spread.

        The Enumerate carries a fresh epoch (``HostSession.new_epoch``), so every tile
        drops whatever identity and grid size an earlier enumeration — by this host or
        another — left in it, takes the new one and reports again (protocol §7.4.4).
        The grid size sent is always 0 × 0 (unknown): a size the host had not verified
        (a mistyped ``--array``) would make the tiles drop frames to the rest of the
        array until the next enumeration. The size is learnt by :meth:`discover`.
        """
        ack = await self.session.command(
            m.Enumerate(
                self.root[0], self.root[1], self.root_yaw, 0, 0, epoch=self.session.new_epoch()
            ),
            dst=LOCAL,
        )
        self.session.root = tile_address(*self.root)
        if settle_s > 0:
            await asyncio.sleep(settle_s)
        return ack

    async def attach(self) -> bool:
        """Use the array as it is already enumerated, without enumerating it again.

        Asks the USB tile for its state: when it has a coordinate, that becomes
        :attr:`root` (whatever the client was made with) and True is returned;
        False when it is not enumerated (then call :meth:`enumerate`).
        """
        request = self.session.make(m.GetState(), dst=LOCAL)
        reply = await self.session.exchange(request)  # the frame: its src is the tile's address
        state = expect_body(request, reply, m.StateReport)  # raises Nacked / UnexpectedReply
        if state.faults & Fault.NOT_ENUMERATED or not is_tile_address(reply.src):
            return False
        self.root = tile_coord(reply.src)
        self.session.root = reply.src
        return True

    async def survey(
        self, *, settle_s: float = 0.2, attempts: int = 10, concurrency: int = 16
    ) -> ArrayTopology:
        """GetNeighbours walks from the root — no Enumerate, no Info — judged as a topology.

        What a program that must not disturb a running array (re-enumeration
        would) uses to learn which tiles there are and the grid they span
        (``grid`` as given to the client, else the bounding box of what answered).
        Walks as :meth:`discover` does, until two agree (on a settled array, the
        first two). Raises :class:`SessionError` if the root does not answer.
        """
        reports, unreachable = await self._settled_walk(settle_s, attempts, concurrency)
        return build_topology(self.root, reports, grid=self.grid, unreachable=unreachable)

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
        reports, unreachable = await self._settled_walk(settle_s, attempts, concurrency)
        infos = await self.cycle((rq.info(rc) for rc in reports), concurrency=concurrency)
        topo = build_topology(
            self.root,
            reports,
            {rc: v for rc, v in infos.items() if isinstance(v, m.Info)},
            grid=self.grid,
            unreachable=unreachable,
        )
        self.topology = topo
        return topo

    async def _settled_walk(
        self, settle_s: float, attempts: int, concurrency: int
    ) -> tuple[dict[TileIndex, m.NeighbourReport], tuple[int, ...]]:
        """Walk until two walks agree and no up link's far end is still unknown (at most
        ``attempts``, ``settle_s`` s apart)."""
        previous: dict[TileIndex, tuple[int, ...]] | None = None
        reports: dict[TileIndex, m.NeighbourReport] = {}
        unreachable: tuple[int, ...] = ()
        for i in range(max(1, attempts)):
            if i:
                await asyncio.sleep(settle_s)
            reports, unreachable = await self._walk(concurrency)
            shape = {rc: (rep.yaw, *rep.neighbour, *rep.link_up) for rc, rep in reports.items()}
            if shape == previous and not _still_learning(reports):
                break
            previous = shape
        return reports, unreachable

    async def _walk(
        self, concurrency: int
    ) -> tuple[dict[TileIndex, m.NeighbourReport], tuple[int, ...]]:
        reports: dict[TileIndex, m.NeighbourReport] = {}
        unreachable: set[int] = set()
        asked: set[TileIndex] = {self.root}
        frontier = [self.root]
        while frontier:
            got = await self.cycle((rq.neighbours(rc) for rc in frontier), concurrency=concurrency)
            if self.root in frontier and not isinstance(got[self.root], m.NeighbourReport):
                # The root must answer: ask once more and let its error through.
                await self.request(rq.neighbours(self.root))
            nxt: list[TileIndex] = []
            for rc, rep in got.items():
                if not isinstance(rep, m.NeighbourReport):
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

    # ------------------------------------------------------------------ queries

    async def ping(self, tile: TileIndex, nonce: int | None = None) -> tuple[m.Pong, float]:
        """Ping ``tile``; returns (Pong, round-trip time in loop seconds, retries included).

        ``nonce`` (u32) defaults to a random one; the session only accepts a Pong
        that echoes it.
        """
        if nonce is None:
            nonce = secrets.randbelow(0x1_0000_0000)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        pong = await self.request(rq.ping(tile, nonce))
        return pong, loop.time() - t0

    async def info(self, tile: TileIndex) -> m.Info:
        return await self.request(rq.info(tile))

    async def state(self, tile: TileIndex) -> m.StateReport:
        """The tile's StateReport (pose array frame, joints rad, mode, counters)."""
        return await self.request(rq.state(tile))

    async def states(
        self, tiles: Iterable[TileIndex], *, concurrency: int = 16
    ) -> dict[TileIndex, m.StateReport]:
        """StateReports of many tiles (one cycle); raises the first failure."""
        return await self._replies((rq.state(t) for t in tiles), concurrency)

    async def neighbours(self, tile: TileIndex) -> m.NeighbourReport:
        return await self.request(rq.neighbours(tile))

    async def get_config(self, tile: TileIndex, key: ConfigKey) -> float:
        return (await self.request(rq.get_config(tile, key))).value

    async def set_config(self, tile: TileIndex, key: ConfigKey, value: float) -> float:
        """Set a runtime variable; returns the value the tile took (Nacked BAD_VALUE if refused)."""
        return (await self.request(rq.set_config(tile, key, value))).value

    # ------------------------------------------------------------------ motion

    async def set_pose(self, tile: TileIndex, pose: Pose, *, saturate: bool = False) -> m.PoseTaken:
        """Move ``tile`` to ``pose`` (δ rad, φ rad, r mm; array frame). Returns the pose taken.

        Raises Nacked (UNREACHABLE_POSE, STRAIN_LIMIT, LATCHED, ...) if refused.
        """
        return await self.request(rq.set_pose(tile, pose, saturate=saturate))

    async def set_joint_angles(self, tile: TileIndex, theta: tuple[float, float, float]) -> m.Ack:
        """Move to joint angles θ₁..θ₃ (rad); Nacked JOINT_LIMIT outside the tile's limits."""
        return await self.request(rq.set_joint_angles(tile, theta))

    def next_batch(self) -> int:
        """A fresh batch id (u16) for :meth:`stage`."""
        self._batch = (self._batch + 1) & 0xFFFF
        return self._batch

    async def stage(
        self,
        poses: Mapping[TileIndex, Pose],
        *,
        batch: int | None = None,
        saturate: bool = False,
        concurrency: int = 16,
    ) -> tuple[int, dict[TileIndex, m.PoseTaken]]:
        """StagePose on every tile of ``poses`` (one cycle); returns (batch, poses taken).

        Raises the first Nacked: a batch is all or nothing for the caller (stage
        again, or commit anyway: tiles that did not stage ignore the Commit).
        """
        if batch is None:
            batch = self.next_batch()
        staged = (rq.stage_pose(rc, p, batch=batch, saturate=saturate) for rc, p in poses.items())
        return batch, await self._replies(staged, concurrency)

    async def commit(self, batch: int, *, start_delay_us: int = 20_000) -> m.Message:
        """Broadcast Commit: every tile with ``batch`` staged starts together after the delay."""
        return await self.session.broadcast(m.Commit(batch, start_delay_us))

    async def hold(self, tile: TileIndex) -> m.Ack:
        """Safe hold: hold the measured angles (not latched)."""
        return await self.request(rq.hold(tile))

    async def stop(self, tile: TileIndex) -> m.Ack:
        """Decelerate at acc_max and hold (not latched)."""
        return await self.request(rq.stop(tile))

    async def vibrate(
        self, tile: TileIndex, amplitude: float = 10.0, frequency: float = 10.0
    ) -> m.Ack:
        """r oscillation of ``amplitude`` mm at ``frequency`` Hz; amplitude 0 stops it."""
        return await self.request(rq.vibrate(tile, amplitude, frequency))

    async def estop(self, tile: TileIndex | None = None) -> m.Ack | m.Message:
        """Emergency stop (latched) one tile, or every tile by broadcast when ``tile`` is None."""
        if tile is None:
            return await self.session.broadcast(m.EmergencyStop())
        return await self.request(rq.estop(tile))

    async def identify(self, tile: TileIndex | None, seconds: float = 5.0) -> m.Ack | m.Message:
        """Blink one tile's indicator for ``seconds`` (0 stops), or every tile's when ``tile`` is
        None (a broadcast: not acknowledged)."""
        if tile is None:
            return await self.session.broadcast(m.Identify(seconds))
        return await self.request(rq.identify(tile, seconds))

    async def resume(self, tile: TileIndex) -> m.Ack:
        """Clear the emergency-stop and watchdog latches."""
        return await self.request(rq.resume(tile))

    # ------------------------------------------------------------------ calibration

    async def calibration(self, tile: TileIndex) -> m.Calibration:
        return await self.request(rq.calibration(tile))

    async def set_calibration(
        self,
        tile: TileIndex,
        zero: tuple[int, int, int],
        reversed_: tuple[bool, bool, bool] = (False, False, False),
    ) -> m.Ack:
        """Store encoder zero counts (0..16383) and directions; the tile persists them."""
        return await self.request(rq.set_calibration(tile, zero, reversed_))

    # ------------------------------------------------------------------ heartbeats

    async def heartbeat(self) -> m.Message:
        """One broadcast Heartbeat (arms every tile's watchdog the first time)."""
        return await self.session.broadcast(m.Heartbeat())

    @contextlib.asynccontextmanager
    async def keepalive(self, period_s: float = 0.1) -> AsyncIterator[None]:
        """Heartbeats every ``period_s`` s while the block runs (:meth:`HostSession.keep_alive`,
        owned by a TaskGroup). Keep ``period_s`` well under the tiles' heartbeat timeout
        (default 0.5 s)."""
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(self.session.keep_alive(period_s), name="heartbeats")
            try:
                yield
            finally:
                task.cancel()

    async def broadcast(self, body: m.Body) -> m.Message:
        """Send ``body`` to every tile (never answered)."""
        return await self.session.broadcast(body)


def _still_learning(reports: Mapping[TileIndex, m.NeighbourReport]) -> bool:
    """Some up link's far end is not known by address yet (enumeration still spreading)."""
    return any(
        up and addr == UNASSIGNED
        for rep in reports.values()
        for up, addr in zip(rep.link_up, rep.neighbour, strict=True)
    )
