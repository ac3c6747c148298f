"""Seeded fault injection for the sim bus: what to inject, and counts of what was.

Every probability is per byte or per frame, independent and identically distributed
(Bernoulli). Draws come from one ``random.Random`` per cable direction, seeded from
the bus seed and the cable's name, so a run is repeatable and the faults on one link
do not depend on how much traffic another carried.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields

__all__ = ["FaultCounters", "FaultModel"]


@dataclass(frozen=True)
class FaultModel:
    """Fault probabilities of one cable direction (all default 0: a perfect wire).

    Per byte (of the frame handed to ``send``):

    * ``byte_drop_rate`` — the byte is lost (a framing error at the receiver); its
      wire time still elapses.
    * ``byte_corrupt_rate`` — one of its 8 data bits, chosen uniformly, is flipped.
    * ``byte_insert_rate`` — a spurious uniformly random byte (line noise read as a
      start bit) is received before it, taking one byte time.
    * ``byte_gap_rate`` — the sender stalls for ``gap_bytes`` idle byte times before it
      (an interrupt hiccup), splitting the frame in time.

    Per frame:

    * ``frame_drop_rate`` — the whole frame is lost (its wire time still elapses).
    * ``frame_delay_rate`` — the sender starts the frame late by a delay drawn
      uniformly from [0, ``frame_delay_max``] seconds; later frames queue behind it
      (a serial wire never reorders).
    """

    byte_drop_rate: float = 0.0
    byte_corrupt_rate: float = 0.0
    byte_insert_rate: float = 0.0
    byte_gap_rate: float = 0.0
    gap_bytes: int = 4
    frame_drop_rate: float = 0.0
    frame_delay_rate: float = 0.0
    frame_delay_max: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.endswith("_rate") and not 0.0 <= value <= 1.0:
                raise ValueError(f"{f.name} must be a probability in [0, 1], got {value}")
        if self.gap_bytes < 1:
            raise ValueError(f"gap_bytes must be ≥ 1 byte time, got {self.gap_bytes}")
        if not self.frame_delay_max >= 0.0:
            raise ValueError(f"frame_delay_max must be ≥ 0 s, got {self.frame_delay_max}")

    @property
    def touches_bytes(self) -> bool:
        """True if any per-byte fault can occur."""
        return (
            self.byte_drop_rate
            + self.byte_corrupt_rate
            + self.byte_insert_rate
            + self.byte_gap_rate
        ) > 0.0


@dataclass
class FaultCounters:
    """What a cable direction (or a whole bus, summed) carried and what was injected."""

    frames_sent: int = 0
    bytes_sent: int = 0
    bytes_delivered: int = 0
    bytes_dropped: int = 0
    bytes_corrupted: int = 0
    bytes_inserted: int = 0
    byte_gaps: int = 0
    frames_dropped: int = 0
    frames_delayed: int = 0
    #: Bytes lost because the cable was cut while they were in flight or sent.
    bytes_lost_to_cut: int = 0
    #: Bytes lost because the receiving end was dead (tile killed) or closed.
    bytes_lost_to_dead_end: int = 0

    def __iadd__(self, other: FaultCounters) -> FaultCounters:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self


class BernoulliStream:
    """Positions of successes in an endless run of Bernoulli(p) trials.

    Draws the gap to the next success (geometric), so the cost is per fault, not per
    byte — an error rate of 1e-4 costs almost nothing on a busy link.
    """

    __slots__ = ("_gap", "_log_q", "_p", "_rng")

    def __init__(self, rng: random.Random, p: float) -> None:
        self._rng = rng
        self._p = p
        self._log_q = math.log1p(-p) if 0.0 < p < 1.0 else 0.0
        self._gap = self._draw()

    def _draw(self) -> float:
        if self._p <= 0.0:
            return math.inf
        if self._p >= 1.0:
            return 0
        return math.floor(math.log(1.0 - self._rng.random()) / self._log_q)

    def hits(self, n: int) -> list[int]:
        """Advance by ``n`` trials; return the 0-based indices among them that succeed."""
        out: list[int] = []
        pos = self._gap
        while pos < n:
            out.append(int(pos))
            pos += 1 + self._draw()
        self._gap = pos - n
        return out
