"""The host heartbeat watchdog (sans-I/O: the caller passes the loop time).

Rules (``docs/protocol.md``, States):

* The watchdog is *disarmed* until the first heartbeat arrives; a tile that was
  never told to keep alive never trips (bring-up with single commands works).
* Once armed, if no heartbeat arrives for ``timeout`` seconds it *trips*: the
  agent puts the motors in safe hold and the watchdog *latches*.
* While latched, heartbeats do not clear it and motion commands are refused;
  only an explicit resume clears the latch (and re-arms on the next heartbeat).

(The conformance self-test's faulty variant that forgets to latch wraps the
Heartbeat handler: :func:`tilenet.agent.faults.never_latching`.)
"""

from __future__ import annotations

__all__ = ["HeartbeatWatchdog"]


class HeartbeatWatchdog:
    """Heartbeat-loss detector with a latch. Times are loop seconds."""

    __slots__ = ("deadline", "latched", "timeout", "trips")

    def __init__(self, timeout: float) -> None:
        if not timeout > 0:
            raise ValueError(f"heartbeat timeout must be > 0 s, got {timeout}")
        self.timeout = timeout
        #: Loop time at which the watchdog trips; ``None`` while disarmed.
        self.deadline: float | None = None
        self.latched = False
        #: How many times it tripped since start.
        self.trips = 0

    @property
    def armed(self) -> bool:
        return self.deadline is not None

    def feed(self, now: float) -> None:
        """A heartbeat arrived at ``now``: the deadline moves (a latch stays set)."""
        self.deadline = now + self.timeout

    def check(self, now: float) -> bool:
        """True exactly once when the watchdog trips at ``now``."""
        deadline = self.deadline
        if deadline is None or self.latched or now < deadline:
            return False
        self.latched = True
        self.trips += 1
        # Disarm: after resume, the next heartbeat arms it again.
        self.deadline = None
        return True

    def resume(self) -> None:
        """Clear the latch (an explicit resume command); stays disarmed until
        the next heartbeat."""
        self.latched = False
        self.deadline = None

    def set_timeout(self, timeout: float, now: float) -> None:
        """Change the timeout (configuration set); an armed deadline moves."""
        if not timeout > 0:
            raise ValueError(f"heartbeat timeout must be > 0 s, got {timeout}")
        if self.deadline is not None:
            self.deadline = now + timeout
        self.timeout = timeout
