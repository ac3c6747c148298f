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
from collections.abc import Callable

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
    """Calls attached tick functions every ``period`` s of loop time."""

    def __init__(self, period: float) -> None:
        if not period > 0:
            raise ValueError(f"ticker period must be > 0 s, got {period}")
        self.period = period
        self._ticks: dict[int, LateBound] = {}
        #: Times a tick ran more than one period late and the schedule was re-anchored.
        self.overruns = 0
        #: Ticks whose function raised (logged; the other agents still tick).
        self.errors = 0

    def attach(self, key: int, tick: TickFn | LateBound) -> None:
        """Tick ``tick`` (late-bound: see :meth:`LateBound.of`)."""
        self._ticks[key] = LateBound.of(tick)

    def detach(self, key: int) -> None:
        self._ticks.pop(key, None)

    def __len__(self) -> int:
        return len(self._ticks)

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
            elif delay < -period:
                self.overruns += 1
                t0, k = loop.time(), 0
            now = loop.time()
            for tick in list(self._ticks.values()):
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
