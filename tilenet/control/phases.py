"""What every per-object controller reports to the coordinator: phases and results.

:class:`Phase` is the shared vocabulary of what a controller is doing (the
coordinator reads the final phases, :data:`TERMINAL_PHASES`, to end a run, and
WAITING to see an object held back by its reservations); :class:`Event` names
why a phase changed. A step's result is a :class:`StepResult`: the
:class:`ControllerState` (the paper's controller state), the
:class:`~tilenet.control.commands.CommandSet` for every tile, the tiles the
controller serves, and what happened (:class:`PhaseChange`,
:class:`RegionEntry`). The paper's state machine
(:mod:`tilenet.control.state_machine`) fixes which events move between which
phases in its transition table; another controller
(:mod:`tilenet.control.interface`) reports through the same types.

Units: mm and rad, array frame (x east, y north); times in loop seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from tilenet.aliases import TileIndex
from tilenet.control.commands import CommandSet
from tilenet.regions import RegionError, RegionId, RegionKind

__all__ = [
    "ACTIVE_PHASES",
    "TERMINAL_PHASES",
    "ControllerState",
    "Event",
    "Phase",
    "PhaseChange",
    "RegionEntry",
    "StepResult",
    "TargetError",
]


class Phase(StrEnum):
    """What the controller is doing."""

    STARTING = "STARTING"  #: no region confirmed yet; tiles neutral
    CENTRING = "CENTRING"  #: PID-centring the object on a tile on the way
    MOVING = "MOVING"  #: table poses for current → next region
    VIBRATING = "VIBRATING"  #: stuck: the moving poses, every tile vibrating
    POSITIONING = "POSITIONING"  #: PID toward the target point on the target tile
    WAITING = "WAITING"  #: the next move's tiles are not granted yet; own tiles neutral
    REACHED = "REACHED"  #: target reached; tiles neutral (final)
    TRACKING_LOST = "TRACKING_LOST"  #: object not visible; tiles hold
    OFF_ARRAY = "OFF_ARRAY"  #: object left the array; tiles hold (final)
    NO_PATH = "NO_PATH"  #: the target cannot be reached; tiles hold (final)


class Event(StrEnum):
    """Why the phase changes."""

    ENTERED_TILE = "entered tile"  #: a TILE region on the way (centre there first)
    ENTERED_REGION = "entered region"  #: a region to pass through
    ENTERED_TARGET_TILE = "entered target tile"
    ENTERED_TARGET = "entered target region"  #: a non-TILE target: reached on entry
    CENTRED = "centred"
    CENTRING_TIMEOUT = "centring timed out"
    STUCK = "stuck"
    AT_TARGET = "at target"
    LOST = "tracking lost"
    FOUND = "tracking back"
    LEFT_ARRAY = "left the array"
    NO_PATH = "no path"
    NEW_TARGET = "new target"
    BLOCKED = "move not granted"  #: the coordinator's gate refused the next move's tiles
    GRANTED = "move granted"  #: ... and has now granted them


#: Phases left only through a new target (or never, OFF_ARRAY).
TERMINAL_PHASES = frozenset({Phase.REACHED, Phase.OFF_ARRAY, Phase.NO_PATH})

#: Phases in which the tiles are driven (rather than holding or neutral).
ACTIVE_PHASES = frozenset({Phase.CENTRING, Phase.MOVING, Phase.VIBRATING, Phase.POSITIONING})


class TargetError(RegionError):
    """A target point that is not on the array: ``target`` (x, y) mm, ``outline``
    the array's (x_min, x_max, y_min, y_max) mm."""

    def __init__(
        self, target: tuple[float, float], outline: tuple[float, float, float, float]
    ) -> None:
        self.target = target
        self.outline = outline
        x0, x1, y0, y1 = outline
        super().__init__(
            f"target ({target[0]:.1f}, {target[1]:.1f}) mm is off the array: expected "
            f"x in [{x0:.1f}, {x1:.1f}] and y in [{y0:.1f}, {y1:.1f}] mm"
        )


@dataclass(frozen=True, slots=True)
class ControllerState:
    """The paper's controller state after one step.

    ``object_xy`` (mm, array frame) is None while the object is not visible;
    ``region`` is the confirmed region (None before the first); ``next_region``
    the planned next one (None at the target); ``time_in_region`` (s) since the
    region was confirmed (or tracking resumed); ``moving`` whether the tiles are
    being driven (an active phase) rather than holding or neutral;
    ``candidate`` the region the object is in now, pending its dwell;
    ``distance_mm`` to the centring or target point while one applies.
    """

    time: float
    phase: Phase
    object_xy: tuple[float, float] | None
    region: RegionId | None
    region_kind: RegionKind | None
    next_region: RegionId | None
    time_in_region: float
    moving: bool
    candidate: RegionId | None
    distance_mm: float | None
    target: tuple[float, float]
    target_region: RegionId


@dataclass(frozen=True, slots=True)
class PhaseChange:
    """One transition of the machine, for the structured log."""

    time: float
    old: Phase
    new: Phase
    event: Event
    detail: str = ""


@dataclass(frozen=True, slots=True)
class RegionEntry:
    """A confirmed region entry and what it did to the route."""

    time: float
    region: RegionId
    previous: RegionId | None
    replanned: bool
    reason: str
    path: tuple[RegionId, ...]


@dataclass(frozen=True, slots=True)
class StepResult:
    """One step's outcome: the ``state``, the ``commands`` for every tile, what
    happened (``changes``, ``entries``) and the tiles the controller *serves*:
    those whose command in ``commands`` is meant for its object (the tiles of
    its current and next region while it acts on them). With several objects
    the coordinator sends only these tiles' commands (the other tiles are
    another object's or neutral); with one object it sends every tile's."""

    state: ControllerState
    commands: CommandSet
    changes: tuple[PhaseChange, ...]
    entries: tuple[RegionEntry, ...]
    served: frozenset[TileIndex] = frozenset()

    @property
    def done(self) -> bool:
        """True in a final phase (reached, off the array, no path)."""
        return self.state.phase in TERMINAL_PHASES
