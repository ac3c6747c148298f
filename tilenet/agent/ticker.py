"""One task that drives the setpoint ticks of many agents (a simulator optimisation).

On hardware every tile runs its own fixed-rate loop. In one process, hundreds
of agents each sleeping to their own deadline cost one timer, one future and
one task wake-up per tile per tick — the largest part of a virtual array's
per-tile cost. A :class:`SharedTicker` keeps the same semantics (absolute
deadlines ``t0 + k·period`` on the loop clock, no drift) but wakes once per
period and calls every attached agent's tick in attachment order, so a tick
of a 32×32 array is one wake-up and 1024 plain calls.

An agent attaches only while its setpoint period equals the ticker's; when a
SetConfig changes its rate it detaches and runs its own loop (see
:meth:`tilenet.agent.TileAgent.run`).

Both clocks can look their tick up by attribute at every tick
(:class:`LateBound` ``(agent, "_tick")``, or a bound method given as the tick),
not the function captured when attached, so a replacement put there later (a
test wrapping ``agent._tick`` to record every setpoint) is what runs — on
hardware-like own timers and under the shared ticker alike.
"""

from __future__ import annotations

import asyncio
import bisect
import heapq
from collections.abc import Callable, Iterable

import structlog

__all__ = ["DeadlineTimer", "LateBound", "SharedTicker", "TickFn"]

_log = structlog.get_logger("tilenet.agent")

TickFn = Callable[[float], None]


def _unset(now: float) -> None:
    raise RuntimeError("LateBound without a function called as a plain callable")


class LateBound:
    """``tick(now)`` looked up as ``getattr(obj, name)`` on every call (module docstring).

    ``LateBound(agent, "_tick")`` names the attribute explicitly (it may hold any
    callable, e.g. a ``functools.partial``); :meth:`of` derives it from a bound
    method, and calls any other callable as it is.
    """

    __slots__ = ("fn", "name", "obj")

    def __init__(self, obj: object | None, name: str = "", fn: TickFn | None = None) -> None:
        #: The object the tick is looked up on (None: call ``fn`` as it is).
        self.obj = obj
        self.name = name
        self.fn: TickFn = fn if fn is not None else _unset

    @classmethod
    def of(cls, tick: TickFn | LateBound) -> LateBound:
        """``tick`` itself if already late-bound; a bound method ``obj.name`` looked up
        on ``obj`` at every call; any other callable called as it is."""
        if isinstance(tick, LateBound):
            return tick
        obj = getattr(tick, "__self__", None)
        name = getattr(tick, "__name__", None)
        if obj is not None and name is not None and getattr(obj, name, None) == tick:
            return cls(obj, name, tick)
        return cls(None, "", tick)

    def __call__(self, now: float) -> None:
        obj = self.obj
        if obj is None:
            self.fn(now)
        else:
            getattr(obj, self.name)(now)


class SharedTicker:
    """Calls attached tick functions every ``period`` s of loop time.

    **Quiescence** (``quiescent=True``, module docstring of
    :mod:`tilenet.agent.setpoint_loop` for the rule): an attached tile that
    has nothing to do asks to :meth:`sleep` until a loop time; it is then not
    called until the first period whose time is at or after it, or until
    :meth:`wake` (a frame arrived), or until ``watch(now)`` — called at the
    start of every period, before any tick — names it (its encoders read
    differently than at its previous call: the simulator's vectorised check,
    so it is called every period). Awake tiles are called in
    attachment order whatever sleeps, so a run is the same, frame for frame,
    as one where every tile ticks every period.
    """

    def __init__(
        self,
        period: float,
        *,
        quiescent: bool = False,
        watch: Callable[[float], Iterable[int]] | None = None,
    ) -> None:
        if not period > 0:
            raise ValueError(f"ticker period must be > 0 s, got {period}")
        self.period = period
        #: Whether attached ticks may :meth:`sleep` (else sleep requests are ignored).
        self.quiescent = quiescent
        #: ``watch(now)`` → keys of sleeping ticks to wake this period (or None).
        self.watch = watch
        self._ticks: dict[int, LateBound] = {}
        self._rank: dict[int, int] = {}
        self._next_rank = 0
        #: Ranks of the awake ticks, ascending (attachment order), and rank → key.
        self._awake: list[int] = []
        self._key_of: dict[int, int] = {}
        #: Sleeping keys → generation of their wake-up entry in ``_wakeups``.
        self._asleep: dict[int, int] = {}
        self._wakeups: list[tuple[float, int, int, int]] = []  # (time, rank, key, generation)
        self._generation = 0
        self._going_to_sleep: dict[int, float] = {}
        #: Times a tick ran more than one period late and the schedule was re-anchored.
        self.overruns = 0
        #: Ticks whose function raised (logged; the other agents still tick).
        self.errors = 0
        #: Tick calls made, and tick calls skipped because the tile slept.
        self.calls = 0

    def attach(self, key: int, tick: TickFn | LateBound) -> None:
        """Tick ``tick`` (late-bound: see :meth:`LateBound.of`), awake."""
        self.detach(key)
        rank = self._next_rank
        self._next_rank += 1
        self._ticks[key] = LateBound.of(tick)
        self._rank[key] = rank
        self._key_of[rank] = key
        self._awake.append(rank)  # the highest rank so far: stays sorted

    def detach(self, key: int) -> None:
        if self._ticks.pop(key, None) is None:
            return
        rank = self._rank.pop(key)
        del self._key_of[rank]
        self._asleep.pop(key, None)
        self._going_to_sleep.pop(key, None)
        i = bisect.bisect_left(self._awake, rank)
        if i < len(self._awake) and self._awake[i] == rank:
            del self._awake[i]

    def __len__(self) -> int:
        return len(self._ticks)

    @property
    def sleeping(self) -> int:
        """How many attached ticks are asleep now."""
        return len(self._asleep)

    def is_asleep(self, key: int) -> bool:
        return key in self._asleep

    def sleep(self, key: int, until: float) -> None:
        """Do not call ``key``'s tick before loop time ``until`` (s) unless woken.

        Called from inside that tick; takes effect when this period's ticks are
        done. Ignored unless the ticker is ``quiescent`` and ``key`` attached.
        """
        if self.quiescent and key in self._ticks:
            self._going_to_sleep[key] = until

    def wake(self, key: int) -> None:
        """Call ``key``'s tick again from the next period on (no-op if awake)."""
        if self._asleep.pop(key, None) is not None:
            bisect.insort(self._awake, self._rank[key])
        else:
            self._going_to_sleep.pop(key, None)

    def _wake_due(self, now: float) -> None:
        """Wake what is due at ``now``: timed wake-ups, then what ``watch`` names."""
        heap, asleep = self._wakeups, self._asleep
        while heap and heap[0][0] <= now:
            _, _, key, generation = heapq.heappop(heap)
            if asleep.get(key) == generation:
                self.wake(key)
        watch = self.watch
        if watch is not None:
            # Called every period (the watch compares with its previous call).
            for key in watch(now):
                if key in asleep:
                    self.wake(key)

    def _fall_asleep(self) -> None:
        """Apply this period's sleep requests (after every tick of the period ran)."""
        going = self._going_to_sleep
        asleep, rank = self._asleep, self._rank
        for key, until in going.items():
            self._generation += 1
            asleep[key] = self._generation
            heapq.heappush(self._wakeups, (until, rank[key], key, self._generation))
        gone = {rank[key] for key in going}
        self._awake = [r for r in self._awake if r not in gone]
        going.clear()

    async def run(self) -> None:
        """Tick until cancelled."""
        loop = asyncio.get_running_loop()
        period = self.period
        t0 = loop.time()
        k = 0
        while True:
            k += 1
            delay = t0 + k * period - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            else:
                # Behind (real time, an array too big for the machine): still let
                # the loop run once per period — frames, signals, timeouts — or a
                # ticker that never catches up would starve everything else.
                await asyncio.sleep(0)
                if delay < -period:
                    self.overruns += 1
                    t0, k = loop.time(), 0
            now = loop.time()
            if self._asleep or self.watch is not None:
                self._wake_due(now)
            ticks, key_of = self._ticks, self._key_of
            awake = self._awake[:]  # a wake() during the period counts from the next one
            self.calls += len(awake)
            for rank in awake:
                key = key_of.get(rank)
                if key is None:
                    continue  # detached by an earlier tick of this period
                tick = ticks[key]
                # LateBound.__call__ inlined: one frame less per agent per tick.
                obj = tick.obj
                try:
                    if obj is None:
                        tick.fn(now)
                    else:
                        getattr(obj, tick.name)(now)
                except Exception as exc:  # one tile's bug must not stop the others
                    self.errors += 1
                    _log.error("tick_failed", error=repr(exc))
            if self._going_to_sleep:
                self._fall_asleep()


class DeadlineTimer:
    """One agent's own fixed-rate clock: ``tick(now)`` every ``period`` s via ``call_at``.

    The deadlines are absolute, ``t0 + k·period`` on the loop clock, so the rate
    never drifts; a tick more than one period late re-anchors the schedule and
    skips the backlog (counted in ``overruns``). A timer callback instead of a
    sleeping task costs one heap entry per tick and no future or task switch;
    the owner (the agent's :meth:`~tilenet.agent.TileAgent.run`) cancels it in
    its ``finally``, so it never outlives the agent.
    """

    def __init__(self, period: float, tick: TickFn | LateBound) -> None:
        if not period > 0:
            raise ValueError(f"timer period must be > 0 s, got {period}")
        self.period = period
        self._tick = LateBound.of(tick)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._handle: asyncio.TimerHandle | None = None
        self._t0 = 0.0
        self._k = 0
        self.overruns = 0
        self.errors = 0

    @property
    def running(self) -> bool:
        return self._handle is not None

    def start(self) -> None:
        """Start ticking one period from now (call inside the running loop)."""
        loop = self._loop = asyncio.get_running_loop()
        self.cancel()
        self._t0, self._k = loop.time(), 0
        self._arm(loop)

    def retime(self, period: float) -> None:
        """Change the period; the schedule restarts from now."""
        if not period > 0:
            raise ValueError(f"timer period must be > 0 s, got {period}")
        self.period = period
        if self._handle is not None:
            self.start()

    def cancel(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None

    def _arm(self, loop: asyncio.AbstractEventLoop) -> None:
        self._k += 1
        self._handle = loop.call_at(self._t0 + self._k * self.period, self._fire)

    def _fire(self) -> None:
        loop = self._loop
        assert loop is not None
        now = loop.time()
        if now - (self._t0 + self._k * self.period) > self.period:
            self.overruns += 1
            self._t0, self._k = now, 0
        tick = self._tick
        obj = tick.obj
        try:
            # LateBound.__call__ inlined, as in SharedTicker.run.
            if obj is None:
                tick.fn(now)
            else:
                getattr(obj, tick.name)(now)
        except Exception as exc:  # logged and counted; the next tick still comes
            self.errors += 1
            _log.error("tick_failed", t=now, error=repr(exc))
        self._arm(loop)
