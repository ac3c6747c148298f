"""Running a coroutine in virtual time: a fresh ``looptime`` loop whose clock jumps.

:func:`run_virtual` is how every simulated run that has no real I/O is driven
(the virtual array in tests and the CLI, the closed loop, the benches).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

import looptime

__all__ = ["run_virtual"]

T = TypeVar("T")


def run_virtual(
    main: Callable[[], Coroutine[Any, Any, T]], *, start: float = 0.0, noop_cycles: int = 1
) -> T:
    """Run ``main()`` to completion on a fresh ``looptime`` loop (virtual time from ``start`` s).

    Sleeps cost no wall time: the clock jumps to the next timer whenever the loop
    is idle, so a virtual array runs as fast as its CPU work allows and is
    deterministic for a seed. Real I/O (pseudo-terminals) does not mix with it.

    ``noop_cycles``: empty loop iterations looptime spins before each clock jump
    (its default is 42, for I/O or threads that may still deliver). Nothing
    outside the loop feeds a virtual array — the bus is in-process — so when no
    handle is ready only a timer can make one ready, and one spin gives the same
    run, bit for bit; the 41 spins saved were ~1/3 of an idle 8×8 array's CPU
    (and cut a 15 s closed-loop cube run from 4.6 to 3.3 s of CPU).
    Pass 42 when ``main`` waits on threads or real file descriptors.
    """
    loop = looptime.new_event_loop(start=start, noop_cycles=noop_cycles)
    try:
        return loop.run_until_complete(main())
    finally:
        with contextlib.suppress(Exception):
            loop.run_until_complete(loop.shutdown_asyncgens())
        loop.close()
