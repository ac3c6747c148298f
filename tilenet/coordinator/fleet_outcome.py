"""What a several-object tick and run return: :class:`FleetStep`, :class:`ObjectOutcome`,
:class:`FleetOutcome` (times in loop seconds, positions mm, array frame)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tilenet.control.commands import CommandSet
from tilenet.control.phases import StepResult

__all__ = ["FleetOutcome", "FleetStep", "ObjectOutcome"]


@dataclass(frozen=True, slots=True)
class FleetStep:
    """One tick: the ``commands`` sent (every object's served tiles; the rest
    neutral), each live object's step ``results`` by id, and ``done`` — every
    object has ended (reached, failed or retired) and none is expected."""

    commands: CommandSet
    results: Mapping[int, StepResult]
    done: bool


@dataclass(frozen=True, slots=True)
class ObjectOutcome:
    """How one object's part ended: ``phase`` (its final one, or the one it was in
    when the run ended; ``RETIRED:<reason>`` phases are the simulator's, e.g. an
    object that fell off), ``time_s`` from its arrival to its end, ``finished_s``
    from the run's first tick (None if it never ended), the confirmed ``path``,
    ``waits`` (moves refused, then granted) and ``waited_s``."""

    object_id: int
    kind: str
    phase: str
    reached: bool
    time_s: float
    finished_s: float | None
    path: tuple[str, ...]
    reason: str
    waits: int
    waited_s: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "object": self.object_id,
            "kind": self.kind,
            "phase": self.phase,
            "reached": self.reached,
            "time_s": self.time_s,
            "finished_s": self.finished_s,
            "path": list(self.path),
            "reason": self.reason,
            "waits": self.waits,
            "waited_s": self.waited_s,
        }


@dataclass(frozen=True, slots=True)
class FleetOutcome:
    """How a several-object run ended: every object's outcome, the ``makespan_s``
    (first tick to the last object reached; None if none was), the run's
    ``time_s``, and the coordination figures: cooperative ``plans`` made, their
    ``conflicts_resolved`` (objects that had to wait, reroute or yield, summed
    over plans), ``waits_resolved`` (run-time refusals later granted),
    ``deadlocks`` broken, ``reservation_conflicts`` (an object found on tiles
    held by another)."""

    objects: tuple[ObjectOutcome, ...]
    makespan_s: float | None
    time_s: float
    plans: int
    conflicts_resolved: int
    waits_resolved: int
    deadlocks: int
    reservation_conflicts: int
    ticks: int
    commands_sent: int

    @property
    def reached(self) -> int:
        return sum(o.reached for o in self.objects)

    @property
    def all_reached(self) -> bool:
        return bool(self.objects) and all(o.reached for o in self.objects)

    def to_dict(self) -> dict[str, Any]:
        return {
            "objects": len(self.objects),
            "reached": self.reached,
            "makespan_s": self.makespan_s,
            "time_s": self.time_s,
            "plans": self.plans,
            "conflicts_resolved": self.conflicts_resolved,
            "waits_resolved": self.waits_resolved,
            "deadlocks": self.deadlocks,
            "reservation_conflicts": self.reservation_conflicts,
            "ticks": self.ticks,
            "commands_sent": self.commands_sent,
        }
