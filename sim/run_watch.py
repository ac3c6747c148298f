"""Watching a closed-loop run from outside: what a run hands to a watcher.

:func:`sim.closed_loop.run_closed_loop` takes an optional :class:`RunWatcher`
and, once the run's parts exist (before the array is set up), calls
``watcher.attach(parts)`` with a :class:`RunParts`. A watcher observes — it
subscribes to the coordinator's events, wraps the pose source or the
tracker's state function, reads the physics — and must not change the run:
it adds no timer and awaits nothing, so a watched virtual-time run gives the
same results as an unwatched one. The viewer's feed
(:mod:`sim.viewer_feed`) is one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from firmware_proto.session import HostSession
from sim.physics import ObjectId, SurfacePhysics
from sim.surface_loop import SurfaceLoop
from sim.tracking import GroundTruthTracker
from sim.virtual_array import VirtualArray
from tilenet.control import ObjectController
from tilenet.coordinator import Coordinator, EventSink, Recorder

__all__ = ["RunParts", "RunWatcher", "WatchedObject"]

#: (x, y) mm, array frame.
Point = tuple[float, float]


@dataclass(frozen=True)
class WatchedObject:
    """One object of the run: the ``key`` its coordinator's events carry
    (``object=...``; "0" for a single-object run), its physics ``object_id``,
    ``kind``, ``start`` and ``targets`` (mm, array frame)."""

    key: str
    object_id: ObjectId
    kind: str
    start: Point
    targets: tuple[Point, ...]


@dataclass(frozen=True)
class RunParts:
    """The parts of one closed-loop run, as built by ``run_closed_loop``.

    ``surface`` couples ``physics`` to the virtual array ``va`` (its ``poses``
    callable is read every pose update); ``trackers`` watch the objects (their
    ``state_fn`` is sampled at the tracker rate); ``events`` is the
    coordinators' sink; ``recorder`` the run's record (JSON lines);
    ``controllers`` by object key; ``session`` the host session to the array.
    """

    va: VirtualArray
    physics: SurfacePhysics
    surface: SurfaceLoop
    trackers: Sequence[GroundTruthTracker]
    events: EventSink
    recorder: Recorder
    session: HostSession
    controllers: Mapping[str, ObjectController]
    objects: Sequence[WatchedObject]
    pose_rate_hz: float
    tracker_hz: float

    @classmethod
    def of_run(
        cls,
        va: VirtualArray,
        physics: SurfacePhysics,
        surface: SurfaceLoop,
        trackers: Sequence[GroundTruthTracker],
        recorder: Recorder,
        coordinators: Mapping[str, Coordinator],
        objects: Sequence[WatchedObject],
    ) -> RunParts:
        """The parts of a run whose coordinators (by object key) share one event sink
        and one session; rates are read from ``surface`` and the first tracker."""
        first = next(iter(coordinators.values()))
        return cls(
            va=va,
            physics=physics,
            surface=surface,
            trackers=tuple(trackers),
            events=first.events,
            recorder=recorder,
            session=first.client.session,
            controllers={k: c.controller for k, c in coordinators.items()},
            objects=tuple(objects),
            pose_rate_hz=1.0 / surface.pose_period,
            tracker_hz=1.0 / trackers[0].period_s if trackers else 0.0,
        )


class RunWatcher(Protocol):
    """Something that observes a closed-loop run (see the module docstring)."""

    def attach(self, parts: RunParts) -> None:
        """Called once, with the run's parts, before the array is set up."""
