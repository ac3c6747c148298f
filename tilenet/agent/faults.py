"""Deliberate misbehaviours, for proving that the conformance suite can fail.

A correct agent runs with :data:`NO_FAULTS`. Each flag turns one firmware rule
off, at the one decision point where that rule is applied, so the conformance
suite's self-test can show that the matching case catches it:

* ``accept_bad_crc`` — frames whose integrity check fails are executed anyway
  (a receiver that ignores CRC errors).
* ``execute_duplicates`` — a retransmitted command (same source and sequence)
  is executed again instead of being acked from the de-duplication cache.
* ``replay_other_requests`` — the de-duplication cache is keyed on (source,
  sequence) alone: a different request reusing a seq inside the window is
  answered with the old cached reply and not executed (the tile's behaviour
  before the cache compared the request).
* ``forward_to_arrival_port`` — a forwarded frame (unicast or broadcast, USB
  arrival included) is also sent back out of the port it arrived on (breaks
  "never back out of the arrival port"); once per (src, seq) per tile, so the
  fault shows without turning into a forwarding storm.
* ``never_latch_heartbeat`` — heartbeat loss puts the tile in safe hold, but
  the next heartbeat clears it without a resume (the watchdog does not latch).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["NO_FAULTS", "AgentFaults"]


@dataclass(frozen=True, slots=True)
class AgentFaults:
    """Which firmware rules to break; all ``False`` is a conforming agent."""

    accept_bad_crc: bool = False
    execute_duplicates: bool = False
    replay_other_requests: bool = False
    forward_to_arrival_port: bool = False
    never_latch_heartbeat: bool = False

    @property
    def any(self) -> bool:
        """True when at least one rule is broken."""
        return (
            self.accept_bad_crc
            or self.execute_duplicates
            or self.replay_other_requests
            or self.forward_to_arrival_port
            or self.never_latch_heartbeat
        )


#: The conforming agent.
NO_FAULTS = AgentFaults()
