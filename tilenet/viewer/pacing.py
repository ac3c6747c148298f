"""Holding a virtual-time run back to the wall clock, so that a person can watch it.

A virtual-time loop (``looptime``) runs as fast as the CPU allows: a 30 s
manipulation may be over in 5 s of wall time, or take 60. :class:`WallClockPacer`
is called at points of the run (the simulator calls it at every plate-pose
update) and, when the loop's clock is ahead of ``speed`` × the wall time since
the first call, *blocks* the loop thread until the wall clock catches up. The
run's virtual timeline is unchanged (nothing is awaited, no timer is added),
so a paced run gives the same results as an unpaced one; a run slower than
real time is simply not held back.

This is the one place that reads the wall clock on purpose (``clock``,
default :func:`time.perf_counter`); it never feeds a time into the run.
Blocking is right only on a virtual-time loop with no real I/O: on a
real-time loop the run already follows the wall clock.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

__all__ = ["WallClockPacer"]


class WallClockPacer:
    """Blocks so that loop time advances at most ``speed`` × wall time (see the module docstring).

    ``speed``: loop seconds per wall second (> 0; 1 = real time, 2 = twice as
    fast); ``clock`` and ``sleep`` are the wall clock and a blocking sleep (s).
    """

    def __init__(
        self,
        speed: float = 1.0,
        *,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(
                f"speed must be a finite number > 0 (loop s per wall s), got {speed!r}"
            )
        self.speed = float(speed)
        self.clock = clock
        self.sleep = sleep
        self._origin: tuple[float, float] | None = None
        #: Wall seconds spent waiting so far.
        self.waited_s = 0.0

    def pace(self, loop_time: float) -> float:
        """Wait until the wall clock has caught up with ``loop_time`` (s); returns the wait (s)."""
        now = self.clock()
        if self._origin is None:
            self._origin = (loop_time, now)
            return 0.0
        t0, w0 = self._origin
        ahead = (loop_time - t0) / self.speed - (now - w0)
        if ahead <= 0:
            return 0.0
        self.sleep(ahead)
        self.waited_s += ahead
        return ahead
