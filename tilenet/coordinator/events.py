"""The coordinator's one event sink: every phase change, command, reply and verdict.

The coordinator reports what happens through :meth:`EventSink.emit` only:
``emit(kind, t, **fields)`` with a typed :class:`EventKind`, the loop time ``t``
(s) and the kind's declared fields (:data:`EVENTS`; a missing or extra field is
a ``TypeError``, so the table below cannot drift from the code). Subscribers
receive each :class:`Event` in order, synchronously:

* structlog (subscribed by default; :func:`log_event`): the kinds with a log
  level, as ``logger.<level>(kind, t=t, **fields)`` on ``tilenet.coordinator``;
* a run recorder (:func:`record_event`, JSON lines or MCAP,
  :mod:`tilenet.coordinator.recording`): every kind — the data streams
  (``track``, ``state``, ``commands``, ``pose_taken``, ``tile_state``,
  ``outcome``) under their own record kind, every other kind as
  ``{"kind": "event", "event": <kind>, ...}``;
* anything else (a live viewer): :meth:`EventSink.subscribe`.

:meth:`EventSink.bind` gives a sink that shares the subscribers and adds
context fields to every event it emits (a coordinator per object tags its
events with ``object=...``).

Conventions of the fields: tiles are ``[row, col]`` (row 0 north, col 0 west);
links ``[[r, c], [r, c]]`` smaller tile first; poses ``[δ rad, φ rad, r mm]``
with δ in the **array** frame (x east, y north, counter-clockwise from +x);
positions mm array frame; joint angles rad; regions as text
(``TILE(0,0)``, ``INTER_TILE((0,0),(0,1))``); times loop seconds.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal

import structlog

from tilenet.coordinator.recording import Recorder

__all__ = [
    "EVENTS",
    "Event",
    "EventKind",
    "EventSink",
    "EventSpec",
    "Subscriber",
    "log_event",
    "record_event",
]

_log = structlog.get_logger("tilenet.coordinator")

LogLevel = Literal["info", "warning", "error"]


class EventKind(StrEnum):
    """What happened; the value is the name in logs and recordings."""

    # setup
    LINK_DOWN = "link_down"
    LINK_MISWIRED = "link_miswired"
    STRAIN_MARGIN = "strain_margin"
    STRAIN_MARGIN_UNREAD = "strain_margin_unread"
    REQUEST_FAILED = "request_failed"
    ARRAY_READY = "array_ready"
    # the control tick
    TRACK = "track"
    STATE = "state"
    PHASE = "phase"
    REGION_ENTERED = "region_entered"
    PLANNING_AROUND = "planning_around"
    # sending
    MATERIAL = "material"
    COMMANDS = "commands"
    POSE_TAKEN = "pose_taken"
    REFUSED = "refused"
    DEADLINE = "deadline"
    # liveness and links
    TILE_STATE = "tile_state"
    NO_REPLY = "no_reply"
    TILE_DEAD = "tile_dead"
    TILE_ALIVE = "tile_alive"
    LINK_DEAD = "link_dead"
    LINK_ALIVE = "link_alive"
    # several objects (tilenet.coordinator.fleet)
    OBJECT_ADDED = "object_added"
    OBJECT_RETIRED = "object_retired"
    COOPERATIVE_PLAN = "cooperative_plan"
    ROUTE_PLANNED = "route_planned"
    RESERVATION_WAIT = "reservation_wait"
    RESERVATION_GRANTED = "reservation_granted"
    RESERVATION_CONFLICT = "reservation_conflict"
    DEADLOCK = "deadlock"
    SERVING = "serving"
    # the end
    SAFE_HOLD = "safe_hold"
    OUTCOME = "outcome"
    OBJECT_OUTCOME = "object_outcome"
    FLEET_OUTCOME = "fleet_outcome"


@dataclass(frozen=True, slots=True)
class EventSpec:
    """One kind's contract: ``fields`` (name → meaning, unit, frame), the structlog
    ``level`` (None: not logged, a high-rate stream) and whether the recorder keeps it
    under its own record kind (``stream``) or as an ``event`` record."""

    fields: Mapping[str, str]
    level: LogLevel | None = "info"
    stream: bool = False


_TILE = "[row, col]"
_LINK = "[[r, c], [r, c]], smaller tile first"
_TILES = "[[row, col], ...]"
_POSE = "[δ rad array frame, φ rad, r mm]"

#: Every kind's fields, log level and record shape.
EVENTS: Mapping[EventKind, EventSpec] = {
    EventKind.LINK_DOWN: EventSpec(
        {"tiles": f"the link at discovery, {_LINK}", "reason": "why it is unusable"},
        "warning",
    ),
    EventKind.LINK_MISWIRED: EventSpec(
        {"tile": _TILE, "port": "physical port N/E/S/W", "reason": "what disagrees"}, "warning"
    ),
    EventKind.STRAIN_MARGIN: EventSpec(
        {
            "host": "the host's configured margin (fraction of L)",
            "tiles": "the root tile's margin",
            "using": "the one planned with",
        }
    ),
    EventKind.STRAIN_MARGIN_UNREAD: EventSpec(
        {"tile": _TILE, "error": "why the root's margin could not be read"}, "warning"
    ),
    EventKind.REQUEST_FAILED: EventSpec(
        {"tile": _TILE, "command": "message type", "error": "the failure"}, "warning"
    ),
    EventKind.ARRAY_READY: EventSpec(
        {
            "tiles": "tiles that answered discovery (count)",
            "grid": "[rows, cols]",
            "dead": _TILES,
            "dead_links": "[link, ...]",
            "strain_margin": "the margin planned with (fraction of L)",
        }
    ),
    EventKind.TRACK: EventSpec(
        {
            "x": "object x, mm array frame",
            "y": "object y, mm array frame",
            "z": "object z, mm",
            "valid": "the tracker saw the object",
        },
        None,
        stream=True,
    ),
    EventKind.STATE: EventSpec(
        {
            "phase": "controller phase",
            "region": "confirmed region or null",
            "next": "next region on the plan or null",
            "time_in_region": "s",
            "moving": "a move is in progress",
            "tracking": "tracker state",
            "label": "the command set's label",
        },
        None,
        stream=True,
    ),
    EventKind.PHASE: EventSpec(
        {
            "old": "phase left",
            "new": "phase entered",
            "trigger": "the event that caused it",
            "detail": "text",
        }
    ),
    EventKind.REGION_ENTERED: EventSpec(
        {
            "region": "region entered",
            "previous": "region left or null",
            "replanned": "the plan changed",
            "reason": "why it was (re)planned",
            "path": "the plan from here, [region, ...]",
        }
    ),
    EventKind.PLANNING_AROUND: EventSpec(
        {"dead": _TILES, "dead_links": "[link, ...]", "blocked": "blocked regions"}, "warning"
    ),
    EventKind.MATERIAL: EventSpec(
        {
            "action": "warned / saturated / refused",
            "label": "the command set's label",
            "violations": "material violations of the set as planned",
            "remaining": "violations left after the action",
            "adjusted": f"tiles whose pose was changed, {_TILES}",
            "scale": "blend factor toward the current poses (1: unchanged)",
        },
        "warning",
    ),
    EventKind.COMMANDS: EventSpec(
        {
            "label": "the command set's label",
            "move": "[[row, col, δ rad, φ rad, r mm], ...], array frame",
            "vibrate": _TILES,
            "hold": _TILES,
        },
        stream=True,
    ),
    EventKind.POSE_TAKEN: EventSpec(
        {
            "tile": _TILE,
            "requested": f"pose sent, {_POSE}",
            "pose": f"pose the tile took, {_POSE}",
            "saturated": "φ was lowered to reach it",
            "staged": "StagePose + Commit (else SetPose)",
        },
        stream=True,
    ),
    EventKind.REFUSED: EventSpec(
        {
            "tile": _TILE,
            "command": "message type",
            "code": "Nack code",
            "detail": "Nack detail",
        },
        "warning",
    ),
    EventKind.DEADLINE: EventSpec(
        {"what": "send / state poll / link poll", "deadline_s": "s"}, "warning"
    ),
    EventKind.TILE_STATE: EventSpec(
        {
            "tile": _TILE,
            "pose": f"measured, {_POSE}",
            "theta_target": "joint targets, rad",
            "theta_measured": "joint readings, rad",
            "moving": "a move is in progress",
            "mode": "tile mode",
            "faults": "fault bits",
        },
        None,
        stream=True,
    ),
    EventKind.NO_REPLY: EventSpec(
        {"tile": _TILE, "consecutive": "requests unanswered in a row"}, "warning"
    ),
    EventKind.TILE_DEAD: EventSpec({"tile": _TILE, "reason": "text"}, "error"),
    EventKind.TILE_ALIVE: EventSpec({"tile": _TILE}, "warning"),
    EventKind.LINK_DEAD: EventSpec(
        {"tiles": _LINK, "reported_by": f"tiles that reported, {_TILES}"}, "error"
    ),
    EventKind.LINK_ALIVE: EventSpec({"tiles": _LINK}, "warning"),
    EventKind.OBJECT_ADDED: EventSpec(
        {
            "object_kind": "cube / puck / sphere / tetrahedron / ...",
            "start": "start (x, y) mm, or null (from the tracker)",
            "target": "target (x, y) mm",
            "controller": "controller name",
            "priority": "planning priority (0 first)",
        }
    ),
    EventKind.OBJECT_RETIRED: EventSpec(
        {"reason": "delivered / fell off / left the array / ...", "phase": "its last phase"}
    ),
    EventKind.COOPERATIVE_PLAN: EventSpec(
        {
            "why": "start / arrival / deviation / deadlock / faults / retry",
            "order": "object ids in the priority order that was planned",
            "attempts": "priority orders tried (count)",
            "unplanned": "{object id: why it has no path}",
            "conflicts_resolved": "objects whose plan waits, reroutes or yields (count)",
        }
    ),
    EventKind.ROUTE_PLANNED: EventSpec(
        {
            "path": "regions to follow, [region, ...]",
            "steps": "plan steps to the target (moves + waits)",
            "waits": "wait steps in the plan",
            "resolution": "none / wait / reroute / yield (against its own shortest path)",
            "cost_mm": "planned cost, mm (weighted moves + waits)",
            "shortest_mm": "its own shortest path's cost, mm",
        }
    ),
    EventKind.RESERVATION_WAIT: EventSpec(
        {
            "move": "[region, region] asked for",
            "tiles": f"its tiles, {_TILES}",
            "reason": "held / order / planning / turn",
            "blockers": "object ids it waits for",
        }
    ),
    EventKind.RESERVATION_GRANTED: EventSpec(
        {"move": "[region, region]", "waited_s": "s it waited"}
    ),
    EventKind.RESERVATION_CONFLICT: EventSpec(
        {"tiles": f"tiles of its region held by others, {_TILES}", "with": "their object ids"},
        "warning",
    ),
    EventKind.DEADLOCK: EventSpec(
        {
            "objects": "the waiting cycle, object ids",
            "yielder": "the object demoted to make way",
            "resolution": "what its new plan does: wait / reroute / yield / none",
        },
        "warning",
    ),
    EventKind.SERVING: EventSpec(
        {
            "tiles": f"tiles the object's controller commands now, {_TILES}",
            "held": f"tiles reserved for it, {_TILES}",
        },
        None,
        stream=True,
    ),
    EventKind.SAFE_HOLD: EventSpec(
        {"tiles": "tiles that acknowledged Hold (count)", "of": "tiles of the grid (count)"}
    ),
    EventKind.OUTCOME: EventSpec(
        {
            "phase": "final phase",
            "reached": "the target was reached",
            "time_s": "s from the first tick",
            "path": "confirmed regions in order",
            "reason": "text",
            "dead_tiles": _TILES,
            "ticks": "control ticks (count)",
            "commands_sent": "requests answered (count)",
            "refusals": "command sets the material policy refused (count)",
            "material": "material decisions by action (counts)",
        },
        stream=True,
    ),
    EventKind.OBJECT_OUTCOME: EventSpec(
        {
            "object_kind": "cube / puck / sphere / tetrahedron / ...",
            "phase": "final phase (or the phase when the run ended)",
            "reached": "the target was reached",
            "time_s": "s from the object's arrival to its end",
            "finished_s": "s from the first tick to its end, or null",
            "path": "confirmed regions in order",
            "reason": "text",
            "waits": "moves it waited for (count)",
            "waited_s": "s it spent waiting",
        },
        stream=True,
    ),
    EventKind.FLEET_OUTCOME: EventSpec(
        {
            "objects": "objects run (count)",
            "reached": "objects that reached their target (count)",
            "makespan_s": "s from the first tick to the last object reached, or null",
            "time_s": "s from the first tick to the end",
            "plans": "cooperative plans made (count)",
            "conflicts_resolved": "plans' waits, reroutes and yields, summed over plans (count)",
            "waits_resolved": "moves refused, then granted (count)",
            "deadlocks": "waiting cycles broken (count)",
            "reservation_conflicts": "objects found on tiles held by another (count)",
            "ticks": "control ticks (count)",
            "commands_sent": "requests answered (count)",
        },
        stream=True,
    ),
}


@dataclass(frozen=True, slots=True)
class Event:
    """One emitted event: ``kind`` at loop time ``t`` (s) with its declared ``fields``
    and the sink's ``context`` (e.g. ``{"object": "cube"}``)."""

    kind: EventKind
    t: float
    fields: Mapping[str, Any]
    context: Mapping[str, Any] = field(default_factory=dict)

    def record(self) -> tuple[str, dict[str, Any]]:
        """(record kind, fields) as a recorder stores it (see the module docstring)."""
        body = {**self.context, **self.fields}
        if EVENTS[self.kind].stream:
            return self.kind.value, body
        return "event", {"event": self.kind.value, **body}


Subscriber = Callable[[Event], None]


class EventSink:
    """Where the coordinator's events go: structlog (``log=True``) and every subscriber."""

    def __init__(self, *, log: bool = True) -> None:
        self._subscribers: dict[int, Subscriber] = {}
        self._ids = itertools.count()
        self._context: Mapping[str, Any] = {}
        if log:
            self.subscribe(log_event)

    def subscribe(self, subscriber: Subscriber) -> Callable[[], None]:
        """Call ``subscriber(event)`` for every event from now on; returns the unsubscribe."""
        key = next(self._ids)
        self._subscribers[key] = subscriber

        def unsubscribe() -> None:
            self._subscribers.pop(key, None)

        return unsubscribe

    def record_to(self, recorder: Recorder) -> Callable[[], None]:
        """Subscribe ``recorder`` (:func:`record_event`); returns the unsubscribe."""
        return self.subscribe(lambda event: record_event(recorder, event))

    def bind(self, **context: Any) -> EventSink:
        """A sink with the same subscribers whose events also carry ``context``."""
        child = EventSink(log=False)
        child._subscribers = self._subscribers
        child._ids = self._ids
        child._context = {**self._context, **context}
        return child

    def emit(self, kind: EventKind, t: float, **fields: Any) -> None:
        """Hand one event to every subscriber, in subscription order.

        Raises TypeError if ``fields`` are not exactly the kind's declared ones.
        """
        declared = EVENTS[kind].fields
        if fields.keys() != declared.keys():
            missing = sorted(declared.keys() - fields.keys())
            extra = sorted(fields.keys() - declared.keys())
            raise TypeError(f"event {kind.value}: missing fields {missing}, unexpected {extra}")
        event = Event(kind, float(t), fields, self._context)
        for subscriber in list(self._subscribers.values()):
            subscriber(event)


def log_event(event: Event) -> None:
    """structlog: ``logger.<level>(kind, t=t, **context, **fields)`` for the logged kinds."""
    level = EVENTS[event.kind].level
    if level is not None:
        getattr(_log, level)(event.kind.value, t=event.t, **event.context, **event.fields)


def record_event(recorder: Recorder, event: Event) -> None:
    """Write ``event`` to ``recorder`` (record kind and fields by :meth:`Event.record`)."""
    kind, fields = event.record()
    recorder.write(kind, event.t, **fields)
