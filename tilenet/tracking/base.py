"""The object-tracker interface: samples of one object's position in the array frame.

Theory of operation
-------------------
A tracker is a source (simulator ground truth, OptiTrack NatNet, a recording)
that *publishes* :class:`TrackSample` values. Consumers read them in two ways:

* ``tracker.latest()`` — the newest sample, never blocks (a control tick uses
  this), and ``tracker.state()`` — :class:`TrackingState` judged from that
  sample's flag and age on the loop clock;
* ``await tracker.sample()`` / ``async for s in tracker`` — wait for the next
  sample newer than the last one this call returned. There is no queue: a slow
  consumer gets the newest sample and the ones in between are skipped (a
  controller wants the freshest position, not a backlog). Meant for one
  consumer; others should use ``latest()``.

A tracker is used as an async context manager: ``__aenter__`` opens its
resources and starts any background pump in a ``TaskGroup`` the tracker owns;
``__aexit__`` (or ``close()``) stops them. A pump failure cancels the body of
the ``async with`` and is raised from it as an ``ExceptionGroup``, as a
``TaskGroup`` does; an exception of the body itself propagates unwrapped.

"Tracking lost" vs "off the array": a tracker only knows whether it can see the
object (:attr:`TrackingState.LOST` — the source flags the body not tracked —
and :attr:`TrackingState.STALE` — no sample for longer than ``timeout_s``).
Whether a valid position lies off the array is the controller's judgement.

Time: ``TrackSample.time`` is the running loop's clock (s) when the sample
reached the host; ``source_time`` is the source's own clock (s), not comparable
with the loop's. Positions are mm in the array frame (x east, y north, z up,
origin at the array centre); yaw is rad about +z, counter-clockwise from +x.
"""

from __future__ import annotations

import asyncio
import enum
import math
from collections.abc import AsyncIterator, Coroutine
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Self

from tilenet.tracking.errors import TrackerClosedError

__all__ = ["DEFAULT_TIMEOUT_S", "ObjectTracker", "TrackSample", "TrackingState"]

#: Age (s) after which the newest sample no longer counts as tracking. At
#: 120 Hz this is 30 missed frames.
DEFAULT_TIMEOUT_S = 0.25


@dataclass(frozen=True, slots=True)
class TrackSample:
    """One observation of one object.

    ``x``, ``y``, ``z``: mm, array frame (NaN when ``valid`` is False and the
    source gave no usable position). ``yaw``: rad about array +z, CCW from +x,
    or None when the source has no orientation. ``valid``: the source says the
    object is tracked in this sample. ``time``: loop clock (s) at arrival.
    ``source_time``: the source's own timestamp (s) or None. ``error_mm``: the
    source's mean marker error (mm) or None.
    """

    time: float
    x: float
    y: float
    z: float
    valid: bool = True
    yaw: float | None = None
    source_time: float | None = None
    object_id: int = 0
    error_mm: float | None = None

    def __post_init__(self) -> None:
        if self.valid and not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ValueError(
                f"a valid TrackSample needs finite x, y (mm), got x={self.x!r}, y={self.y!r}"
            )

    @property
    def xy(self) -> tuple[float, float]:
        """(x, y) in mm, array frame."""
        return (self.x, self.y)

    @property
    def position(self) -> tuple[float, float, float]:
        """(x, y, z) in mm, array frame."""
        return (self.x, self.y, self.z)

    @classmethod
    def lost(
        cls, time: float, *, object_id: int = 0, source_time: float | None = None
    ) -> TrackSample:
        """A sample saying the source could not see the object at ``time``."""
        nan = math.nan
        return cls(time, nan, nan, nan, valid=False, source_time=source_time, object_id=object_id)


class TrackingState(enum.Enum):
    """What the newest sample says about visibility (not about the array)."""

    NO_DATA = "no_data"  #: nothing received yet
    OK = "ok"  #: newest sample valid and younger than the timeout
    LOST = "lost"  #: newest sample flagged not tracked by the source
    STALE = "stale"  #: newest sample older than the timeout (source silent)

    @property
    def tracking(self) -> bool:
        """True only for :attr:`OK`: the position may be acted on."""
        return self is TrackingState.OK


class ObjectTracker:
    """Base of every tracker: publication, waiting, state and lifetime.

    Subclasses implement :meth:`_open` / :meth:`_release` for resources and may
    return long-lived coroutines from :meth:`_background`; they publish with
    :meth:`_publish`. ``timeout_s`` (s) is the age beyond which the newest
    sample makes :meth:`state` report :attr:`TrackingState.STALE`.
    """

    def __init__(self, *, name: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0 s, got {timeout_s!r}")
        self.name = name
        self.timeout_s = float(timeout_s)
        self._latest: TrackSample | None = None
        self._latest_valid: TrackSample | None = None
        self._published = 0
        self._delivered = 0
        self._wakeup: asyncio.Event | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._started = False
        self._closed = False
        self._close_reason = "closed"

    # ---- for subclasses -------------------------------------------------------------

    async def _open(self) -> None:
        """Acquire resources (sockets, files). Called once by ``__aenter__``."""

    async def _release(self) -> None:
        """Release resources. Called once on exit, also after a failure."""

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        """Long-lived coroutines to run while open (pumps, keep-alives)."""
        return []

    def _publish(self, sample: TrackSample) -> None:
        """Make ``sample`` the newest and wake a waiting :meth:`sample`."""
        if self._closed:
            return
        self._latest = sample
        if sample.valid:
            self._latest_valid = sample
        self._published += 1
        if self._wakeup is not None:
            self._wakeup.set()
            self._wakeup = None

    def _finish(self, reason: str) -> None:
        """No more samples will come (e.g. end of a recording); wake waiters."""
        self._close_reason = reason
        self._closed = True
        if self._wakeup is not None:
            self._wakeup.set()
            self._wakeup = None

    # ---- public -------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once no more samples will be published."""
        return self._closed

    @property
    def published(self) -> int:
        """Number of samples published since start."""
        return self._published

    def latest(self) -> TrackSample | None:
        """The newest sample (valid or not), or None before the first. Never blocks."""
        return self._latest

    def latest_valid(self) -> TrackSample | None:
        """The newest sample with ``valid`` True, or None. Never blocks."""
        return self._latest_valid

    def state(self, now: float | None = None) -> TrackingState:
        """Visibility judged from the newest sample at loop time ``now`` (s).

        ``now`` defaults to the running loop's clock.
        """
        sample = self._latest
        if sample is None:
            return TrackingState.NO_DATA
        if now is None:
            now = asyncio.get_running_loop().time()
        if now - sample.time > self.timeout_s:
            return TrackingState.STALE
        if not sample.valid:
            return TrackingState.LOST
        return TrackingState.OK

    async def sample(self) -> TrackSample:
        """Wait for a sample newer than the one this method last returned.

        Raises :class:`TrackerClosedError` once closed (or a recording ended)
        and nothing newer is pending. Put a deadline around it with
        ``asyncio.timeout()`` at the call site.
        """
        while True:
            if not self._started:
                raise TrackerClosedError(self.name, "not started")
            if self._published > self._delivered and self._latest is not None:
                self._delivered = self._published
                return self._latest
            if self._closed:
                raise TrackerClosedError(self.name, self._close_reason)
            if self._wakeup is None:
                self._wakeup = asyncio.Event()
            await self._wakeup.wait()

    def __aiter__(self) -> AsyncIterator[TrackSample]:
        return self._iterate()

    async def _iterate(self) -> AsyncIterator[TrackSample]:
        while True:
            try:
                sample = await self.sample()
            except TrackerClosedError:
                return
            yield sample

    async def close(self) -> None:
        """Stop publishing and cancel background work. Idempotent."""
        self._finish("closed")
        for task in self._tasks:
            task.cancel()

    async def __aenter__(self) -> Self:
        if self._started:
            raise RuntimeError(f"{self.name}: a tracker can be entered only once")
        tg = asyncio.TaskGroup()
        await tg.__aenter__()
        self._tg = tg
        try:
            await self._open()
            self._started = True
            for coro in self._background():
                self._tasks.append(tg.create_task(coro))
        except BaseException:
            await self.close()
            try:
                await tg.__aexit__(None, None, None)
            finally:
                await self._release()
            raise
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()
        assert self._tg is not None
        try:
            # The body's own exception is not handed to the TaskGroup, so it propagates
            # unwrapped; only a failed pump comes out as an ExceptionGroup.
            await self._tg.__aexit__(None, None, None)
        finally:
            await self._release()
