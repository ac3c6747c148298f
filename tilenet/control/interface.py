"""The per-object controller interface: what a controller gets from the coordinator,
and what it must give back.

A controller steers one object to its target on one array. The paper's state
machine (:class:`~tilenet.control.state_machine.Controller`) is one; others
(a strategy for rolling objects, a learned policy) plug in through the same
small surface and are chosen per object kind
(:mod:`tilenet.control.registry`, entry point group ``tilenet.controllers``).

Construction: a :data:`ControllerFactory` is called with a
:class:`ControllerContext` — the array's geometry and regions, the object (its
kind and tracker rigid-body id), its target point and the
:class:`~tilenet.control.config.ControllerConfig` — and returns an
:class:`ObjectController`.

What the coordinator gives a controller, every control tick
(``runtime.tick_s``): the loop time, the newest
:class:`~tilenet.tracking.TrackSample` of *its* object and the tracker's
:class:`~tilenet.tracking.TrackingState`; on a change, the dead tiles and
links (:meth:`ObjectController.set_faults`); with several objects, also

* a **gate** (:data:`MoveGate`, the attribute :attr:`ObjectController.gate`):
  before driving the tiles for a move from region A to region B the controller
  asks ``gate(A, B)``; True means the coordinator has reserved the tiles of A
  and B for this object, False that it must wait (the paper's machine then
  holds its own tiles neutral in phase WAITING and asks again next tick);
  ``None`` (one object) means every move is granted;
* a **route** (:meth:`ObjectController.follow`): the region path the
  coordinator's cooperative planner chose, which the controller follows
  instead of its own shortest path (it replans on its own only when the object
  goes somewhere else, and reports that as a replanned
  :class:`~tilenet.control.phases.RegionEntry` so the coordinator can plan
  again).

What it must give back (:meth:`ObjectController.step` →
:class:`~tilenet.control.phases.StepResult`): a command for every tile, the
set of tiles it *serves* (those commands meant for its object — the tiles of
its current and next region; with several objects only these are sent, and
only when the gate granted them), its state with a
:class:`~tilenet.control.phases.Phase` (final phases end its part of the run;
the coordinator never reads anything else to decide), and what happened.
``step`` is sans-I/O and reads no clock: time arrives as ``now``.

Hooks the coordinator reads (a controller's own dwell and region costs):
:meth:`ObjectController.dwell_s` (how long the object must stay in a region
before it counts as entered) and :attr:`ObjectController.planner` (its
weighted region graph: the cooperative planner plans each object with its own
controller's costs, e.g. a rolling object's preference for the material).

Units: mm and rad, array frame (x east, y north); times in loop seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from tilenet.aliases import TileIndex
from tilenet.control.config import ControllerConfig
from tilenet.control.phases import Phase, StepResult
from tilenet.geometry import ArrayGeometry
from tilenet.planning import NoPathError, RegionPlanner
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking.base import TrackingState, TrackSample

__all__ = [
    "ControllerContext",
    "ControllerFactory",
    "MoveGate",
    "ObjectController",
    "final_reason",
]

#: ``gate(current, next) -> granted``: may the object be moved from region
#: ``current`` into ``next`` now (the tiles of both reserved for it)?
MoveGate = Callable[[RegionId, RegionId], bool]


@dataclass(frozen=True, slots=True)
class ControllerContext:
    """What a controller is built from.

    ``geometry`` the array (``partition`` its regions); ``kind`` the object's
    kind (``"cube"``, ``"puck"``, ``"sphere"``, ``"tetrahedron"`` or another
    name a controller understands); ``object_id`` its tracker rigid-body id;
    ``target`` the goal point (x, y) mm, array frame; ``config`` the
    controller settings.
    """

    geometry: ArrayGeometry
    partition: RegionPartition
    kind: str
    object_id: int
    target: tuple[float, float]
    config: ControllerConfig

    @classmethod
    def build(
        cls,
        geometry: ArrayGeometry,
        kind: str,
        target: tuple[float, float],
        config: ControllerConfig | None = None,
        *,
        object_id: int = 0,
        partition: RegionPartition | None = None,
    ) -> ControllerContext:
        """A context with the partition made from ``geometry`` when not given."""
        return cls(
            geometry,
            partition if partition is not None else RegionPartition(geometry),
            kind,
            object_id,
            (float(target[0]), float(target[1])),
            config if config is not None else ControllerConfig(),
        )


@runtime_checkable
class ObjectController(Protocol):
    """One object's controller; see the module docstring for the contract."""

    #: The settings it runs with (the coordinator reads ``runtime`` and the
    #: material policy from the first object's).
    config: ControllerConfig
    partition: RegionPartition
    #: (rows, cols) of the array.
    shape: tuple[int, int]
    #: The goal point (x, y) mm and its region.
    target: tuple[float, float]
    target_region: RegionId
    #: The coordinator's reservations (None: every move granted).
    gate: MoveGate | None
    #: Why the target cannot be reached, once in NO_PATH.
    no_path: NoPathError | None

    @property
    def phase(self) -> Phase: ...

    @property
    def planner(self) -> RegionPlanner:
        """The weighted region graph it plans on (its region costs)."""
        ...

    def step(self, now: float, sample: TrackSample | None, tracking: TrackingState) -> StepResult:
        """Advance to loop time ``now`` (s) with the object's newest ``sample``."""
        ...

    def set_target(self, target: tuple[float, float], now: float) -> None:
        """Aim at a new point (x, y) mm."""
        ...

    def set_faults(
        self,
        dead_tiles: Iterable[TileIndex],
        dead_links: Iterable[tuple[TileIndex, TileIndex]] = (),
        *,
        now: float,
    ) -> frozenset[RegionId]:
        """Plan around dead tiles and links; returns the regions now blocked."""
        ...

    def follow(self, path: Sequence[RegionId], now: float) -> None:
        """Follow ``path`` (from the confirmed region, or the start region before
        the first confirmation, to the target region) instead of its own plan."""
        ...

    def dwell_s(self, region: RegionId) -> float:
        """Seconds the object must stay in ``region`` before it counts as entered."""
        ...


#: Builds one object's controller from its context.
ControllerFactory = Callable[[ControllerContext], ObjectController]


def final_reason(controller: ObjectController, phase: Phase) -> str | None:
    """Why ``controller``'s part of the run ended in ``phase``, for people, when
    that is a final phase (reached, off the array, no path); None for any other."""
    if phase is Phase.REACHED:
        return f"reached target {controller.target} mm"
    if phase is Phase.OFF_ARRAY:
        return "the object left the array"
    if phase is Phase.NO_PATH:
        return str(controller.no_path)
    return None
