"""Several objects on one array: one controller each, reserved tiles, cooperative routes.

Theory of operation. A :class:`FleetCoordinator` runs the array exactly as the
one-object :class:`~tilenet.coordinator.runtime.Coordinator` does (it is the
same :class:`~tilenet.coordinator.array_runtime.ArrayRuntime`: setup, heartbeats,
polls, sending, safe hold) and, every tick, for each object in priority order:

1. steps its controller (any :class:`~tilenet.control.interface.ObjectController`)
   with that object's tracker sample; the controller asks the gate before every
   move, and the gate is :meth:`~tilenet.coordinator.reservations.Reservations.request`
   (mutual exclusion on tiles, and the plan's order of uses);
2. feeds its confirmed regions to the reservations (progress along its plan)
   and settles what it holds: the tiles of the move it was granted, else those
   of the region it is in;
3. emits its events on a sink bound to it (``object=<id>`` on every record).

Then it plans when something calls for it — the first time every object has a
confirmed region, an object arrived or left, an object strayed from its plan,
the dead tiles changed, a wait cycle persisted for ``deadlock_s``, or (every
``retry_s``) an object had no path — with
:func:`~tilenet.cooperative.plan_cooperative` over the objects' own region
graphs, and imposes each object's path on its controller
(:meth:`~tilenet.control.interface.ObjectController.follow`). A wait cycle (a
deadlock: objects each waiting for the next) is broken by demoting its
lowest-priority object, which the new plan then makes wait, reroute or yield —
the ``deadlock`` event says which. Last, the command set is composed: each
object's commands on the tiles it serves *and* holds, every other tile
neutral (:func:`~tilenet.control.commands.compose`); the ``serving`` stream
records, per object, the tiles it served and held, so a recording shows
whether any tile ever served two objects.

``mode="sequential"`` is the baseline: one object moves at a time, in the
plan's order (the others keep their tiles neutral), planned so that each
starts when the previous one has arrived. ``on_arrival="remove"``: an object
leaves the array at its target (a sorting bin; the caller removes it and calls
:meth:`FleetCoordinator.retire`) instead of parking there.

The run ends when every object has ended (reached its target, left the array,
found no path, or was retired) and :attr:`FleetCoordinator.expect_more` is
False (the simulator's feeder sets it while objects are still to come).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Literal

from tilenet.control.commands import CommandSet, compose
from tilenet.control.config import ControllerConfig
from tilenet.control.interface import ObjectController, final_reason
from tilenet.control.phases import Phase, StepResult
from tilenet.cooperative import Agent, CooperativePlan, footprint, plan_cooperative
from tilenet.coordinator.array_runtime import ArrayRuntime
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.fleet_outcome import FleetOutcome, FleetStep, ObjectOutcome
from tilenet.coordinator.recording import Recorder
from tilenet.coordinator.reservations import Decision, Reservations
from tilenet.coordinator.step_events import emit_step
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient
from tilenet.regions import RegionId, RegionPartition
from tilenet.tasks import ObjectTask
from tilenet.tracking.base import ObjectTracker

__all__ = ["FleetCoordinator", "FleetOutcome", "FleetStep", "ObjectOutcome"]

Mode = Literal["parallel", "sequential"]
OnArrival = Literal["park", "remove"]
_UNMOVABLE = (Phase.TRACKING_LOST, Phase.NO_PATH)


@dataclass(eq=False)
class _Object:
    """The coordinator's record of one object."""

    task: ObjectTask
    controller: ObjectController
    tracker: ObjectTracker
    events: EventSink
    added_at: float
    path: list[RegionId] = field(default_factory=list)
    last_track_time: float | None = None
    result: StepResult | None = None
    finished_at: float | None = None
    retired: str | None = None
    delivered: bool = False
    wait_started: float | None = None
    last_wait: tuple[object, ...] | None = None
    waits: int = 0
    waited_s: float = 0.0
    serving: tuple[frozenset[tuple[int, int]], frozenset[tuple[int, int]]] | None = None
    conflicts_seen: int = 0

    @property
    def id(self) -> int:
        return self.task.id

    @property
    def region(self) -> RegionId | None:
        return None if self.result is None else self.result.state.region


class FleetCoordinator(ArrayRuntime[FleetStep, FleetOutcome]):
    """Several objects on the array behind ``client``; see the module docstring.

    ``config`` gives the runtime settings and the material policy (each object's
    controller keeps its own). Objects are added with :meth:`add_object`
    (before or during :meth:`run`); their trackers must be entered by the caller.
    """

    def __init__(
        self,
        client: ArrayClient,
        geometry: ArrayGeometry,
        config: ControllerConfig | None = None,
        *,
        mode: Mode = "parallel",
        on_arrival: OnArrival = "park",
        recorder: Recorder | None = None,
        events: EventSink | None = None,
        on_tick: Callable[[FleetStep], Awaitable[None]] | None = None,
        link_poll_s: float | None = 1.0,
        deadlock_s: float = 1.0,
        retry_s: float = 1.0,
    ) -> None:
        super().__init__(
            client,
            geometry,
            config or ControllerConfig(),
            recorder=recorder,
            events=events,
            on_tick=on_tick,
            link_poll_s=link_poll_s,
        )
        self.partition = RegionPartition(geometry)
        self.mode: Mode = mode
        self.on_arrival: OnArrival = on_arrival
        self.deadlock_s = deadlock_s
        self.retry_s = retry_s
        self.reservations = Reservations()
        #: Objects still to come (the simulator's feeder): the run does not end.
        self.expect_more = False
        self._objects: dict[int, _Object] = {}
        self._priority: list[int] = []
        self._plan: CooperativePlan | None = None
        self._plan_why: str | None = None
        self._last_plan_at = -math.inf
        self._cycle: tuple[tuple[int, ...], float] | None = None
        self._t0: float | None = None
        self._now = 0.0
        self._composed: tuple[list[tuple[CommandSet, frozenset[tuple[int, int]]]], CommandSet]
        self._composed = ([], CommandSet.hold(self.shape))
        self.plans = 0
        self.conflicts_resolved = 0
        self.deadlocks = 0

    # ------------------------------------------------------------------ objects

    @property
    def object_ids(self) -> tuple[int, ...]:
        """Every object added, in priority order (first planned first)."""
        return tuple(self._priority)

    def controller_of(self, object_id: int) -> ObjectController:
        return self._objects[object_id].controller

    def add_object(
        self, task: ObjectTask, controller: ObjectController, tracker: ObjectTracker, now: float
    ) -> None:
        """Run ``controller`` for ``task``'s object, seen by ``tracker`` (entered by
        the caller), from loop time ``now``; it is planned at the next tick."""
        if task.id in self._objects:
            raise ValueError(f"object {task.id} is already on the array")
        if controller.shape != self.shape:
            raise ValueError(
                f"object {task.id}'s controller is for a {controller.shape} array, not {self.shape}"
            )
        sink = self.events.bind(object=task.id)
        oid = task.id
        controller.gate = lambda current, nxt: self._gate(oid, current, nxt)
        obj = _Object(task, controller, tracker, sink, now)
        self._objects[oid] = obj
        self._priority.append(oid)
        if task.start is not None:
            region = self.partition.region_at(*task.start)
            if region is not None:
                self.reservations.add(oid, region)
        sink.emit(
            EventKind.OBJECT_ADDED,
            now,
            object_kind=task.kind,
            start=None if task.start is None else list(task.start),
            target=list(task.target),
            controller=type(controller).__name__,
            priority=len(self._priority) - 1,
        )
        self._want_plan("arrival")

    def retire(self, object_id: int, reason: str, now: float) -> None:
        """``object_id`` has left the array (delivered, fell off): it holds nothing
        more and is no longer stepped."""
        obj = self._objects[object_id]
        if obj.retired is not None:
            return
        phase = Phase.STARTING if obj.result is None else obj.result.state.phase
        obj.delivered = phase is Phase.REACHED
        obj.retired = reason
        if obj.finished_at is None:
            obj.finished_at = now
        self._close_wait(obj, now, granted=False)
        self.reservations.remove(object_id)
        obj.events.emit(EventKind.OBJECT_RETIRED, now, reason=reason, phase=phase.value)
        self._emit_serving(obj, frozenset(), now)
        self._want_plan("departure")

    def _want_plan(self, why: str) -> None:
        if self._plan_why is None:
            self._plan_why = why

    # ------------------------------------------------------------------ the tick

    def tick(self, now: float) -> FleetStep:
        """Step every object, plan if needed, compose the commands (no I/O)."""
        if self._t0 is None:
            self._t0 = now
        self._now = now
        self._faults(now)
        results: dict[int, StepResult] = {}
        for oid in self._priority:
            obj = self._objects[oid]
            if obj.retired is None:
                results[oid] = self._step(obj, now)
        self._coordinate(now)
        commands = self._compose(results)
        for oid in results:
            obj = self._objects[oid]
            served = results[oid].served & self.reservations.holds(oid)
            self._emit_serving(obj, served, now)
        self.ticks += 1
        live = [o for o in self._objects.values() if o.retired is None]
        done = (
            not self.expect_more
            and bool(self._objects)
            and all(o.result is not None and o.result.done for o in live)
        )
        return FleetStep(commands, results, done)

    def _faults(self, now: float) -> None:
        if not self.liveness.take_changed():
            return
        blocked: set[RegionId] = set()
        for obj in self._objects.values():
            if obj.retired is None:
                blocked |= obj.controller.set_faults(self.dead, self.dead_links, now=now)
        self._planning_around(blocked, now)
        self._want_plan("faults")

    def _step(self, obj: _Object, now: float) -> StepResult:
        sample = obj.tracker.latest()
        tracking = obj.tracker.state(now)
        res = obj.controller.step(now, sample, tracking)
        for entry in res.entries:
            on_plan = self.reservations.entered(obj.id, entry.region)
            if entry.replanned or (not on_plan and self._plan is not None):
                self._want_plan("deviation")
        obj.last_track_time = emit_step(
            obj.events, res, sample, tracking, now, obj.path, obj.last_track_time
        )
        obj.result = res
        self._settle(obj, res, now)
        if res.done:
            if obj.finished_at is None:
                obj.finished_at = now
        else:
            obj.finished_at = None
        return res

    def _settle(self, obj: _Object, res: StepResult, now: float) -> None:
        """What ``obj`` holds after its step: a granted move's tiles while moving,
        else its region's (nothing once it has left the array)."""
        phase = res.state.phase
        if phase is not Phase.WAITING:
            self._close_wait(obj, now, granted=phase in (Phase.MOVING, Phase.VIBRATING))
        if phase in (Phase.MOVING, Phase.VIBRATING):
            return
        if phase is Phase.OFF_ARRAY:
            self.reservations.settle(obj.id, frozenset())
            return
        region = res.state.region or res.state.candidate
        if region is None and obj.task.start is not None:
            region = self.partition.region_at(*obj.task.start)
        if region is not None:
            self.reservations.settle(obj.id, footprint(region))
        self._note_conflicts(obj, now)

    def _note_conflicts(self, obj: _Object, now: float) -> None:
        mine = [c for c in self.reservations.conflicts if c[0] == obj.id]
        for _, tiles, others in mine[obj.conflicts_seen :]:
            obj.events.emit(
                EventKind.RESERVATION_CONFLICT,
                now,
                tiles=[list(t) for t in tiles],
                **{"with": list(others)},
            )
        obj.conflicts_seen = len(mine)

    # ------------------------------------------------------------------ the gate

    def _gate(self, oid: int, current: RegionId, nxt: RegionId) -> bool:
        obj = self._objects[oid]
        now = self._now
        if self.mode == "sequential":
            turn = self._turn()
            if turn != oid:
                tiles = footprint(current, nxt)
                self.reservations.settle(oid, footprint(current))
                blockers = () if turn is None else (turn,)
                self._note_wait(obj, current, nxt, Decision(False, tiles, "turn", blockers), now)
                return False
        decision = self.reservations.request(oid, current, nxt, now)
        self._note_wait(obj, current, nxt, decision, now)
        return decision.granted

    def _turn(self) -> int | None:
        """Sequential mode: the object whose turn it is (the first in the plan's
        order that has not ended), or None before a plan exists."""
        if self._plan is None:
            return None
        for oid in self._plan.order:
            obj = self._objects.get(oid)
            if obj is None or obj.retired is not None or obj.result is None:
                continue
            if not obj.result.done:
                return oid
        return None

    def _note_wait(
        self, obj: _Object, current: RegionId, nxt: RegionId, d: Decision, now: float
    ) -> None:
        move = [str(current), str(nxt)]
        if d.granted:
            if obj.wait_started is not None:
                obj.events.emit(
                    EventKind.RESERVATION_GRANTED, now, move=move, waited_s=now - obj.wait_started
                )
            self._close_wait(obj, now, granted=True)
            return
        key = (current, nxt, d.reason, d.blockers)
        if obj.wait_started is None:
            obj.wait_started = now
        if key != obj.last_wait:
            obj.last_wait = key
            obj.events.emit(
                EventKind.RESERVATION_WAIT,
                now,
                move=move,
                tiles=[list(t) for t in sorted(d.tiles)],
                reason=d.reason,
                blockers=list(d.blockers),
            )

    def _close_wait(self, obj: _Object, now: float, *, granted: bool) -> None:
        if obj.wait_started is None:
            return
        obj.waited_s += now - obj.wait_started
        obj.waits += granted
        obj.wait_started = None
        obj.last_wait = None
        self.reservations.stop_waiting(obj.id)

    # ------------------------------------------------------------------ planning

    def _coordinate(self, now: float) -> None:
        """Break a persisting wait cycle, and plan when something calls for it."""
        cycle = self.reservations.deadlock()
        if cycle is None:
            self._cycle = None
        elif self._cycle is None or self._cycle[0] != cycle:
            self._cycle = (cycle, now)
        elif now - self._cycle[1] >= self.deadlock_s:
            yielder = max(cycle, key=self._priority.index)
            self._priority.remove(yielder)
            self._priority.append(yielder)
            self.deadlocks += 1
            self._cycle = None
            if self._make_plan("deadlock", now):
                assert self._plan is not None
                path = self._plan.paths.get(yielder)
                self.events.emit(
                    EventKind.DEADLOCK,
                    now,
                    objects=list(cycle),
                    yielder=yielder,
                    resolution="wait" if path is None else path.resolution,
                )
            return
        why = self._plan_why
        if why is None and self.reservations.replan_wanted:
            why = "deviation"
        if (
            why is None
            and self._plan is not None
            and self._plan.unplanned
            and now - self._last_plan_at >= self.retry_s
        ):
            why = "retry"
        if why is not None:
            self._make_plan(why, now)

    def _agents(self) -> list[Agent] | None:
        """Every live object as a planning agent, or None while one is not located."""
        agents: list[Agent] = []
        for oid in self._priority:
            obj = self._objects[oid]
            if obj.retired is not None:
                continue
            region = obj.region
            phase = None if obj.result is None else obj.result.state.phase
            if phase is Phase.OFF_ARRAY:
                continue
            if region is None:
                return None
            movable = phase not in _UNMOVABLE
            goal = obj.controller.target_region if movable else region
            agents.append(
                Agent(
                    oid,
                    region,
                    goal,
                    obj.controller.planner,
                    parks=self.on_arrival == "park",
                    movable=movable,
                )
            )
        return agents

    def _make_plan(self, why: str, now: float) -> bool:
        """Plan every located object and impose the routes; False if not yet possible."""
        agents = self._agents()
        if agents is None:
            self._want_plan(why)
            return False
        plan = plan_cooperative(agents, sequential=self.mode == "sequential")
        movable = {a.object_id for a in agents if a.movable}
        for oid, path in plan.paths.items():
            obj = self._objects[oid]
            if oid in movable:
                obj.controller.follow(path.regions, now)
            obj.events.emit(
                EventKind.ROUTE_PLANNED,
                now,
                path=[str(r) for r in path.regions],
                steps=path.arrival,
                waits=path.waits,
                resolution=path.resolution,
                cost_mm=path.cost,
                shortest_mm=path.shortest,
            )
        self.reservations.set_plan(plan)
        self.events.emit(
            EventKind.COOPERATIVE_PLAN,
            now,
            why=why,
            order=list(plan.order),
            attempts=plan.attempts,
            unplanned={str(k): v for k, v in plan.unplanned.items()},
            conflicts_resolved=plan.conflicts_resolved,
        )
        self.plans += 1
        self.conflicts_resolved += plan.conflicts_resolved
        self._plan = plan
        self._plan_why = None
        self._last_plan_at = now
        return True

    # ------------------------------------------------------------------ commands

    def _compose(self, results: dict[int, StepResult]) -> CommandSet:
        parts: list[tuple[CommandSet, frozenset[tuple[int, int]]]] = []
        for oid in self._priority:
            res = results.get(oid)
            if res is not None:
                parts.append((res.commands, res.served & self.reservations.holds(oid)))
        previous, composed = self._composed
        if len(previous) == len(parts) and all(
            a[0] is b[0] and a[1] == b[1] for a, b in zip(previous, parts, strict=True)
        ):
            return composed  # the same set: the sender does not judge it again
        label = "; ".join(
            f"{oid}: {results[oid].commands.label}"
            for oid in self._priority
            if oid in results and results[oid].served
        )
        composed = compose(
            self.shape, parts, saturate=self.config.saturate, label=label or "neutral"
        )
        self._composed = (parts, composed)
        return composed

    def _emit_serving(self, obj: _Object, served: frozenset[tuple[int, int]], now: float) -> None:
        now_serving = (served, self.reservations.holds(obj.id))
        if now_serving != obj.serving:
            obj.serving = now_serving
            obj.events.emit(
                EventKind.SERVING,
                now,
                tiles=[list(t) for t in sorted(served)],
                held=[list(t) for t in sorted(now_serving[1])],
            )

    # ------------------------------------------------------------------ the end

    def _finished(self, result: FleetStep) -> bool:
        return result.done

    def _tracking_ended(self, result: FleetStep) -> bool:
        live = [o for o in self._objects.values() if o.retired is None and o.result is not None]
        return bool(live) and all(
            o.tracker.closed
            and o.result is not None
            and o.result.state.phase is Phase.TRACKING_LOST
            for o in live
        )

    def _outcome(self, elapsed: float, timed_out: bool) -> FleetOutcome:
        now = asyncio.get_running_loop().time()
        t0 = self._t0 if self._t0 is not None else now
        outcomes = tuple(
            self._object_outcome(self._objects[oid], now, t0, timed_out) for oid in self._priority
        )
        done = [o.finished_s for o in outcomes if o.reached and o.finished_s is not None]
        outcome = FleetOutcome(
            objects=outcomes,
            makespan_s=max(done) if done else None,
            time_s=elapsed,
            plans=self.plans,
            conflicts_resolved=self.conflicts_resolved,
            waits_resolved=sum(o.waits for o in outcomes),
            deadlocks=self.deadlocks,
            reservation_conflicts=len(self.reservations.conflicts),
            ticks=self.ticks,
            commands_sent=self.commands_sent,
        )
        for o in outcomes:
            fields = o.to_dict()
            fields.pop("object")
            fields["object_kind"] = fields.pop("kind")
            self._objects[o.object_id].events.emit(EventKind.OBJECT_OUTCOME, now, **fields)
        self.events.emit(EventKind.FLEET_OUTCOME, now, **outcome.to_dict())
        return outcome

    def _object_outcome(
        self, obj: _Object, now: float, t0: float, timed_out: bool
    ) -> ObjectOutcome:
        phase = Phase.STARTING if obj.result is None else obj.result.state.phase
        reached = obj.delivered if obj.retired is not None else phase is Phase.REACHED
        ctl = obj.controller
        if obj.retired is not None:
            reason, phase_name = obj.retired, f"RETIRED:{obj.retired}"
            if obj.delivered:
                phase_name = Phase.REACHED.value
        else:
            phase_name = phase.value
            final = final_reason(ctl, phase)
            if final is not None:
                reason = final
            elif timed_out:
                reason = f"time limit: still {phase.value}"
            else:
                reason = f"stopped in {phase.value}"
        finished = obj.finished_at
        return ObjectOutcome(
            object_id=obj.id,
            kind=obj.task.kind,
            phase=phase_name,
            reached=reached,
            time_s=(finished if finished is not None else now) - obj.added_at,
            finished_s=None if finished is None else finished - t0,
            path=tuple(str(r) for r in obj.path),
            reason=reason,
            waits=obj.waits,
            waited_s=obj.waited_s,
        )
