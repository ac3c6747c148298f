"""The manipulation state machine: from object samples to every tile's command.

Rules (paper, "Controller" and "Experimental Setup"; thresholds in
:class:`~tilenet.control.config.ControllerConfig`):

1. A region counts as entered only once the object's centre has stayed in it
   for ``dwell_s`` (0.5 s). Until then the previous region stays *confirmed*
   and the tiles keep their commands. Each confirmed entry is fed to the
   :class:`~tilenet.planning.Route`, which replans (a cached lookup) when the
   object went somewhere unplanned.
2. On confirming a TILE region on the way, the object is first centred there:
   a PID on that tile's tilt, δ toward the region centre, every other tile at
   the neutral pose. Centred = within ``reach_tolerance_mm`` (15 mm) for
   ``reach_hold_s`` (1 s); after ``centring_timeout_s`` it moves on anyway.
3. Moving from region A to the planned next region B, every tile takes its pose
   from the canonical table mapped onto the 2×2 block of A and B
   (:class:`~tilenet.transitions.TransitionPoseMap`).
4. After ``stuck_s`` (5 s) moving in the same confirmed region, every
   tile vibrates about its pose (r ± 10 mm at 10 Hz) until the object enters
   another region.
5. On confirming the target region: a TILE target is approached point to point
   (the same PID, goal = the target point); reached = within 15 mm for 1 s. A
   target in the material is reached on entry (there is no stable point there).
   Once reached, every tile goes to the neutral pose.
6. When the tracker cannot see the object (lost or stale), every tile holds;
   when it sees it again the machine resumes the phase it was in, with the
   region clock and the dwell restarted.
7. An object whose centre stays off the array for ``dwell_s`` stops the run:
   every tile holds (OFF_ARRAY). No path to the target (dead tiles, blocked
   regions) does the same (NO_PATH).
8. With several objects (not in the paper: :mod:`tilenet.control.interface`),
   every move from A to B first asks the coordinator's :attr:`Controller.gate`
   for the tiles of A and B; until it grants them the machine WAITs with its
   own tiles neutral (a granted move restarts the stuck clock). A route the
   coordinator imposes (:meth:`Controller.follow`) replaces the shortest path;
   the target counts as entered only at the end of that route (it may pass
   through the target region on the way, or leave it to make way).

Theory of operation: the machine is sans-I/O. :meth:`Controller.step` takes the
loop time, the newest :class:`~tilenet.tracking.TrackSample` and the tracker's
:class:`~tilenet.tracking.TrackingState`, and returns a :class:`StepResult`:
the paper's state (object position, next region, time in region, region kind,
moving flag) as :class:`ControllerState`, the :class:`CommandSet` for every
tile, and what happened (phase changes, region entries). Phases change only
through :data:`TRANSITIONS`, a table of (phase, event) → phase; an event the
table does not allow in the current phase raises :class:`ControllerStateError`
(a bug, never the object's behaviour). Reaching, leaving the array and having
no path are final until :meth:`Controller.set_target` names a new target.

This is one :class:`~tilenet.control.interface.ObjectController`: its
hooks are :meth:`Controller.dwell_s` (rule 1) and :attr:`Controller.planner`
(region costs from ``config.planning``); a subclass may change the commands of
a move by overriding :meth:`Controller.transition_commands`. Phases, events
and results are the shared ones of :mod:`tilenet.control.phases`.

Units: mm and rad, array frame (x east, y north); times in loop seconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.control.centring import CentringPID
from tilenet.control.commands import CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.interface import MoveGate
from tilenet.control.phases import (
    ACTIVE_PHASES,
    TERMINAL_PHASES,
    ControllerState,
    Event,
    Phase,
    PhaseChange,
    RegionEntry,
    StepResult,
    TargetError,
)
from tilenet.planning import ImposedPathError, NoPathError, RegionPlanner, Route
from tilenet.regions import RegionId, RegionKind, RegionPartition
from tilenet.tracking.base import TrackingState, TrackSample
from tilenet.transitions import TransitionPoseMap

__all__ = [
    "TERMINAL_PHASES",
    "TRANSITIONS",
    "Controller",
    "ControllerState",
    "ControllerStateError",
    "Event",
    "Phase",
    "PhaseChange",
    "RegionEntry",
    "StepResult",
    "TargetError",
]  # the phases and results are re-exported from tilenet.control.phases


#: ``None`` as a destination means "the phase before tracking was lost".
RESUME: None = None

_ENTRIES: dict[Event, Phase | None] = {
    Event.ENTERED_TILE: Phase.CENTRING,
    Event.ENTERED_REGION: Phase.MOVING,
    Event.ENTERED_TARGET_TILE: Phase.POSITIONING,
    Event.ENTERED_TARGET: Phase.REACHED,
    Event.LEFT_ARRAY: Phase.OFF_ARRAY,
    Event.NO_PATH: Phase.NO_PATH,
    Event.LOST: Phase.TRACKING_LOST,
}

#: The whole machine: phase → {event → next phase}. Not listed = not allowed.
TRANSITIONS: dict[Phase, dict[Event, Phase | None]] = {
    Phase.STARTING: {**_ENTRIES},
    Phase.CENTRING: {
        **_ENTRIES,
        Event.CENTRED: Phase.MOVING,
        Event.CENTRING_TIMEOUT: Phase.MOVING,
    },
    Phase.MOVING: {**_ENTRIES, Event.STUCK: Phase.VIBRATING, Event.BLOCKED: Phase.WAITING},
    Phase.VIBRATING: {**_ENTRIES, Event.BLOCKED: Phase.WAITING},
    Phase.WAITING: {**_ENTRIES, Event.GRANTED: Phase.MOVING},
    Phase.POSITIONING: {**_ENTRIES, Event.AT_TARGET: Phase.REACHED},
    Phase.TRACKING_LOST: {
        Event.FOUND: RESUME,
        Event.NO_PATH: Phase.NO_PATH,
        Event.NEW_TARGET: Phase.STARTING,
    },
    Phase.REACHED: {Event.NEW_TARGET: Phase.STARTING},
    Phase.OFF_ARRAY: {},
    Phase.NO_PATH: {Event.NEW_TARGET: Phase.STARTING},
}
for _phase in (
    Phase.STARTING,
    Phase.CENTRING,
    Phase.MOVING,
    Phase.VIBRATING,
    Phase.POSITIONING,
    Phase.WAITING,
):
    TRANSITIONS[_phase][Event.NEW_TARGET] = Phase.STARTING


class ControllerStateError(RuntimeError):
    """An event the transition table does not allow in the current phase (a bug)."""

    def __init__(self, phase: Phase, event: Event) -> None:
        self.phase = phase
        self.event = event
        allowed = ", ".join(e.name for e in TRANSITIONS[phase]) or "none"
        super().__init__(
            f"can't handle event {event.name} in phase {phase.name}; allowed: {allowed}"
        )


#: Phases :meth:`Controller.follow` may restart when a route changes where it stops.
_RESTARTABLE = frozenset(
    {
        Phase.REACHED,
        Phase.POSITIONING,
        Phase.CENTRING,
        Phase.MOVING,
        Phase.VIBRATING,
        Phase.WAITING,
    }
)


class Controller:
    """The state machine for one object on one array; see the module docstring.

    ``partition`` fixes the array; ``target`` is the goal point (x, y) mm in the
    array frame (:class:`TargetError` if off the array). ``planner`` and
    ``pose_map`` default to ones built from ``config`` (planning weights, pose
    table, φ meaning, plate model).
    """

    def __init__(
        self,
        partition: RegionPartition,
        target: tuple[float, float],
        config: ControllerConfig | None = None,
        *,
        planner: RegionPlanner | None = None,
        pose_map: TransitionPoseMap | None = None,
    ) -> None:
        self.config = cfg = config or ControllerConfig()
        self.partition = partition
        self.shape = (partition.rows, partition.cols)
        self.planner = planner or RegionPlanner(partition, cfg.planning)
        self.pose_map = pose_map or TransitionPoseMap(
            partition, cfg.load_table(), plate_model=cfg.plate_model
        )
        self.phase = Phase.STARTING
        self.route: Route | None = None
        self.confirmed: RegionId | None = None
        self.region_since = 0.0
        self.candidate: RegionId | None = None
        self.candidate_since = 0.0
        self._has_candidate = False
        self._near_since: float | None = None
        self._resume_phase = Phase.STARTING
        self.phase_since = 0.0
        self._pid = CentringPID(cfg.centring)
        self._changes: list[PhaseChange] = []
        self._entries: list[RegionEntry] = []
        self._distance: float | None = None
        self.no_path: NoPathError | None = None
        #: The coordinator's reservations: asked before every move (None: all granted).
        self.gate: MoveGate | None = None
        self._imposed: tuple[RegionId, ...] | None = None
        self.dead_tiles: frozenset[TileIndex] = frozenset()
        self.dead_links: frozenset[tuple[TileIndex, TileIndex]] = frozenset()
        # Cached command sets: table poses per (current, next), hold and neutral.
        self._neutral_poses: npt.NDArray[np.float64] = np.empty((*self.shape, 3))
        self._neutral_poses[...] = NEUTRAL_POSE
        self._neutral = CommandSet.move(self._neutral_poses, saturate=cfg.saturate, label="neutral")
        self._hold = CommandSet.hold(self.shape)
        self._moves: dict[tuple[RegionId, RegionId], CommandSet] = {}
        self._vibrations: dict[tuple[RegionId, RegionId], CommandSet] = {}
        self._waiting: dict[RegionId, CommandSet] = {}
        self._last_commands = self._neutral
        self._set_target_point(target)

    # -- configuration -----------------------------------------------------------------

    def _set_target_point(self, target: tuple[float, float]) -> None:
        x, y = float(target[0]), float(target[1])
        rid = self.partition.region_at(x, y)
        if rid is None:
            raise TargetError((x, y), self.partition.outline)
        self.target = (x, y)
        self.target_region = rid

    def set_target(self, target: tuple[float, float], now: float) -> None:
        """Aim at a new point (x, y) mm; replans from the confirmed region at once."""
        self._set_target_point(target)
        self.route = None
        self.no_path = None
        self._imposed = None
        if self.phase is Phase.OFF_ARRAY:
            return
        self._fire(Event.NEW_TARGET, now, f"target ({self.target[0]:.1f}, {self.target[1]:.1f})")
        if self.confirmed is not None:
            self._confirm(self.confirmed, now)

    def set_faults(
        self,
        dead_tiles: Iterable[TileIndex],
        dead_links: Iterable[tuple[TileIndex, TileIndex]] = (),
        *,
        now: float,
    ) -> frozenset[RegionId]:
        """Plan around dead tiles (every region they act on) and dead links (the
        strip between the two tiles, whose strain check is blind).

        Returns the regions now blocked. If the target can no longer be reached the
        machine goes to NO_PATH.
        """
        tiles = frozenset(dead_tiles)
        links = frozenset(tuple(sorted(link)) for link in dead_links)
        blocked = set(self.partition.regions_touching(tiles))
        for a, b in links:
            rid = RegionId.inter_tile(a, b)
            if rid in self.partition:
                blocked.add(rid)
        self.dead_tiles = tiles
        self.dead_links = frozenset((a, b) for a, b in links)
        self.planner.set_blocked(blocked)
        if self.route is not None and self.phase not in TERMINAL_PHASES:
            try:
                update = self.route.refresh()
            except NoPathError as exc:
                self._to_no_path(exc, now)
            else:
                self._entries.append(
                    RegionEntry(
                        now,
                        update.plan.current,
                        self.confirmed,
                        update.replanned,
                        update.reason,
                        update.plan.path,
                    )
                )
        return frozenset(blocked)

    def follow(self, path: Sequence[RegionId], now: float) -> None:
        """Follow ``path`` (region ids from the confirmed region — or, before the
        first confirmation, from the region the object starts in — to the target
        region) instead of the planner's shortest path. Raises
        :class:`~tilenet.planning.ImposedPathError` for a path that does not fit.

        A machine at its target (positioning or reached) starts again when the
        path leaves the target region (the object makes way for another); one on
        its way that is told to stop where it is (a path of one region, the
        target) starts positioning; one that had found no path starts again.
        """
        p = tuple(path)
        if not p or p[-1] != self.target_region:
            raise ImposedPathError(p, f"a path ending at the target region {self.target_region}")
        if self.route is None or self.confirmed is None:
            self._imposed = p
            return
        if p[0] != self.confirmed:
            raise ImposedPathError(p, f"a path from the confirmed region {self.confirmed}")
        self.route.impose(p)
        at_target = self.phase in (Phase.REACHED, Phase.POSITIONING)
        at_end = len(p) == 1
        if self.phase is Phase.NO_PATH or (at_target != at_end and self.phase in _RESTARTABLE):
            # At the target but routed away (or routed to stop here): start again.
            self.no_path = None
            self._fire(Event.NEW_TARGET, now, "route imposed: " + " → ".join(map(str, p)))
            self._confirm(self.confirmed, now)

    def dwell_s(self, region: RegionId) -> float:
        """Seconds the object must stay in ``region`` to count as entered (rule 1):
        ``config.dwell_s`` for every region (a hook for other controllers)."""
        return self.config.dwell_s

    # -- the step ------------------------------------------------------------------------

    def step(self, now: float, sample: TrackSample | None, tracking: TrackingState) -> StepResult:
        """Advance to loop time ``now`` (s) with the newest ``sample`` and ``tracking``."""
        self._distance = None
        commands = self._advance(now, sample, tracking)
        self._last_commands = commands
        result = StepResult(
            self._state(now, sample if tracking.tracking else None),
            commands,
            tuple(self._changes),
            tuple(self._entries),
            self._served(),
        )
        self._changes.clear()
        self._entries.clear()
        return result

    def _advance(
        self, now: float, sample: TrackSample | None, tracking: TrackingState
    ) -> CommandSet:
        phase = self.phase
        if phase in TERMINAL_PHASES:
            return self._commands_for_phase(now, None)
        visible = tracking.tracking and sample is not None and sample.valid
        if not visible:
            if phase is Phase.STARTING and tracking is TrackingState.NO_DATA:
                return self._neutral
            if phase is not Phase.TRACKING_LOST:
                self._fire(Event.LOST, now, tracking.value)
            return self._hold
        assert sample is not None
        if phase is Phase.TRACKING_LOST:
            self._fire(Event.FOUND, now, f"resuming {self._resume_phase.name}")
            self._has_candidate = False
            self.region_since = now
            self._near_since = None
            self._pid.reset()
        xy = (sample.x, sample.y)
        self._dwell(now, xy)
        if self.phase in TERMINAL_PHASES:
            return self._commands_for_phase(now, None)
        return self._commands_for_phase(now, xy)

    def _dwell(self, now: float, xy: tuple[float, float]) -> None:
        rid = self.partition.region_at(*xy)
        if not self._has_candidate or rid != self.candidate:
            self.candidate = rid
            self.candidate_since = now
            self._has_candidate = True
        dwell = self.config.dwell_s if rid is None else self.dwell_s(rid)
        held = now - self.candidate_since >= dwell
        if not held:
            return
        if rid is None:
            self._fire(Event.LEFT_ARRAY, now, f"object at ({xy[0]:.1f}, {xy[1]:.1f}) mm")
        elif rid != self.confirmed or self.phase is Phase.STARTING:
            self._confirm(rid, now)

    def _confirm(self, rid: RegionId, now: float) -> None:
        previous = self.confirmed
        self.confirmed = rid
        self.region_since = now
        self._near_since = None
        self._pid.reset()
        try:
            if self.route is None:
                self.route = Route(self.planner, rid, self.target_region)
                replanned, reason = False, "start"
                imposed, self._imposed = self._imposed, None
                if imposed is not None and imposed[0] == rid:
                    self.route.impose(imposed)
                plan = self.route.plan
            else:
                update = self.route.enter(rid)
                replanned, reason, plan = update.replanned, update.reason, update.plan
        except NoPathError as exc:
            self._to_no_path(exc, now)
            return
        self._entries.append(RegionEntry(now, rid, previous, replanned, reason, plan.path))
        if rid == self.target_region and plan.next is None:
            event = (
                Event.ENTERED_TARGET_TILE if rid.kind is RegionKind.TILE else Event.ENTERED_TARGET
            )
        elif rid.kind is RegionKind.TILE and self.config.centre_on_tiles:
            event = Event.ENTERED_TILE
        else:
            event = Event.ENTERED_REGION
        self._fire(event, now, str(rid))

    def _to_no_path(self, exc: NoPathError, now: float) -> None:
        self.no_path = exc
        self._fire(Event.NO_PATH, now, str(exc))

    def _fire(self, event: Event, now: float, detail: str = "") -> None:
        row = TRANSITIONS[self.phase]
        if event not in row:
            raise ControllerStateError(self.phase, event)
        new = row[event]
        if new is None:
            new = self._resume_phase
        if event is Event.LOST:
            self._resume_phase = self.phase
        self._changes.append(PhaseChange(now, self.phase, new, event, detail))
        self.phase = new
        self.phase_since = now

    # -- commands ------------------------------------------------------------------------

    def _commands_for_phase(self, now: float, xy: tuple[float, float] | None) -> CommandSet:
        phase = self.phase
        cfg = self.config
        if phase in (Phase.STARTING, Phase.REACHED):
            return self._neutral
        if phase in (Phase.TRACKING_LOST, Phase.OFF_ARRAY, Phase.NO_PATH):
            return self._hold
        assert xy is not None
        assert self.confirmed is not None
        assert self.route is not None
        time_in = now - self.phase_since
        if phase is Phase.CENTRING:
            goal = self.partition.region(self.confirmed).centre
            if self._reached(now, xy, goal):
                self._fire(Event.CENTRED, now, f"within {cfg.reach_tolerance_mm} mm")
            elif time_in >= cfg.centring_timeout_s:
                self._fire(Event.CENTRING_TIMEOUT, now, f"{time_in:.2f} s")
            else:
                return self._push(now, xy, goal, self.confirmed, "centring")
        elif phase is Phase.POSITIONING:
            if self._reached(now, xy, self.target):
                self._fire(Event.AT_TARGET, now, f"within {cfg.reach_tolerance_mm} mm")
                return self._neutral
            return self._push(now, xy, self.target, self.confirmed, "positioning")
        return self._moving_commands(now, self.confirmed, self.route)

    def _moving_commands(self, now: float, current: RegionId, route: Route) -> CommandSet:
        """MOVING, VIBRATING or WAITING: the move to the route's next region, once granted."""
        nxt = route.next
        if nxt is None:  # only a stale route can get here; hold rather than guess
            return self._hold
        if self.gate is not None and not self.gate(current, nxt):
            if self.phase is not Phase.WAITING:
                self._fire(Event.BLOCKED, now, f"{current} → {nxt}")
            return self._waiting_commands(current)
        if self.phase is Phase.WAITING:
            self._fire(Event.GRANTED, now, f"{current} → {nxt}")
        moving_for = now - self.phase_since
        if self.phase is Phase.MOVING and moving_for >= self.config.stuck_s:
            self._fire(Event.STUCK, now, f"{moving_for:.2f} s moving in {current}")
        return self.transition_commands(current, nxt, vibrate=self.phase is Phase.VIBRATING)

    def _reached(self, now: float, xy: tuple[float, float], goal: tuple[float, float]) -> bool:
        d = math.hypot(goal[0] - xy[0], goal[1] - xy[1])
        self._distance = d
        if d > self.config.reach_tolerance_mm:
            self._near_since = None
            return False
        if self._near_since is None:
            self._near_since = now
        return now - self._near_since >= self.config.reach_hold_s

    def _push(
        self,
        now: float,
        xy: tuple[float, float],
        goal: tuple[float, float],
        region: RegionId,
        label: str,
    ) -> CommandSet:
        out = self._pid.update(now, xy, goal)
        poses = self._neutral_poses.copy()
        row, col = region.tiles[0]
        poses[row, col] = out.pose
        return CommandSet.move(poses, saturate=self.config.saturate, label=f"{label} {region}")

    def _waiting_commands(self, region: RegionId) -> CommandSet:
        """Every tile neutral (the coordinator sends only this object's own tiles)."""
        cached = self._waiting.get(region)
        if cached is None:
            cached = self._neutral.with_poses(self._neutral_poses, label=f"waiting in {region}")
            self._waiting[region] = cached
        return cached

    def transition_commands(self, current: RegionId, nxt: RegionId, *, vibrate: bool) -> CommandSet:
        """Every tile's command for moving the object from ``current`` into ``nxt``
        (rule 3; vibrating about those poses after ``stuck_s``, rule 4). Cached per
        pair; a subclass may drive a move differently. Only the tiles of the two
        regions are sent when several objects share the array."""
        key = (current, nxt)
        moves = self._moves.get(key)
        if moves is None:
            poses = self.pose_map.poses(current, nxt)
            moves = CommandSet.move(
                poses.as_array(), saturate=self.config.saturate, label=f"{current}→{nxt}"
            )
            self._moves[key] = moves
        if not vibrate:
            return moves
        vib = self._vibrations.get(key)
        if vib is None:
            vib = self._vibrations[key] = self.vibrating(moves)
        return vib

    def vibrating(self, moves: CommandSet) -> CommandSet:
        """``moves`` vibrating about its poses (rule 4: r ± ``vibrate_amplitude_mm``
        at ``vibrate_frequency_hz``), labelled ``vibrate <its label>``."""
        cfg = self.config
        return moves.vibrating(
            cfg.vibrate_amplitude_mm, cfg.vibrate_frequency_hz, label=f"vibrate {moves.label}"
        )

    # -- state -----------------------------------------------------------------------------

    def _state(self, now: float, sample: TrackSample | None) -> ControllerState:
        rid = self.confirmed
        route = self.route
        return ControllerState(
            time=now,
            phase=self.phase,
            object_xy=None if sample is None else (sample.x, sample.y),
            region=rid,
            region_kind=None if rid is None else rid.kind,
            next_region=None if route is None or self.phase in TERMINAL_PHASES else route.next,
            time_in_region=0.0 if rid is None else now - self.region_since,
            moving=self.phase in ACTIVE_PHASES,
            candidate=self.candidate,
            distance_mm=self._distance,
            target=self.target,
            target_region=self.target_region,
        )

    def _served(self) -> frozenset[TileIndex]:
        """The tiles whose commands are meant for this object now: the confirmed
        region's, and the next region's while moving into it; none before the
        first region is confirmed or once the object has left the array."""
        rid = self.confirmed
        phase = self.phase
        if rid is None or phase in (Phase.STARTING, Phase.OFF_ARRAY):
            return frozenset()
        tiles = set(rid.tiles)
        if phase in (Phase.MOVING, Phase.VIBRATING) and self.route is not None:
            nxt = self.route.next
            if nxt is not None:
                tiles.update(nxt.tiles)
        return frozenset(tiles)

    @property
    def last_commands(self) -> CommandSet:
        return self._last_commands
