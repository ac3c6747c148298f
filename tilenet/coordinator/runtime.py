"""The coordinator: the controller run against a real (or virtual) tile array.

Theory of operation. A :class:`Coordinator` owns nothing it did not open: it is
handed an entered :class:`~tilenet.tracking.ObjectTracker`, an
:class:`~tilenet.host.ArrayClient` on an open session, and a controller (any
:class:`~tilenet.control.interface.ObjectController`; the paper's is
:class:`~tilenet.control.Controller`). :meth:`Coordinator.run`:

1. *Setup* (:func:`~tilenet.coordinator.lifecycle.set_up_array`): enumerate and
   discover the array, resume every tile, read the strain margin the tiles
   enforce, and plan around tiles that did not answer and links that are down.
2. *Run*, under one ``TaskGroup``: the session's heartbeat loop broadcasts
   Heartbeat every ``runtime.heartbeat_s`` (the tiles' watchdog holds them if it
   stops), a poll task reads every tile's StateReport every ``runtime.poll_s``
   (liveness, motor angles for the recording), a link task reads every live
   tile's NeighbourReport every ``link_poll_s`` (stretched so the polls stay
   within 5 % of the root link; :mod:`tilenet.coordinator.links`), and the
   control loop ticks every ``runtime.tick_s``: read the tracker's newest sample
   and state, step the controller (:meth:`Coordinator.tick`), and send what
   changed (:class:`~tilenet.coordinator.sending.Sender`). Each poll and each
   send stage is one :meth:`~tilenet.host.ArrayClient.cycle`.
3. *Exit*, in ``finally`` whatever happened (target reached, error,
   cancellation): every tile is put in safe hold
   (:func:`~tilenet.coordinator.lifecycle.safe_hold`), heartbeats stop.

Dead tiles and links (:class:`~tilenet.coordinator.liveness.Liveness`) make the
controller replan at the next tick (or go to NO_PATH when nothing else leads to
the target). Everything that happens is emitted on :attr:`Coordinator.events`
(:mod:`tilenet.coordinator.events`): logged with structlog, written to the
``recorder`` when one is given, and handed to any other subscriber.

The run ends when the controller reaches a final phase (reached, off the
array, no path), when the tracker has ended (a recording ran out) while
tracking is lost, on :meth:`Coordinator.request_stop`, or after
``max_time_s``. The array side (setup, polls, sending, safe hold, the run loop) is
:class:`~tilenet.coordinator.array_runtime.ArrayRuntime`, shared with the
several-object :class:`~tilenet.coordinator.fleet.FleetCoordinator`; this
module is the one-object control part. Time is the running loop's only, so the coordinator runs
unchanged in virtual time and in the closed-loop simulation (give it a
``GroundTruthTracker`` and an ``ArrayClient`` on the virtual array's host link).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from tilenet.aliases import TileIndex
from tilenet.control.interface import ObjectController, final_reason
from tilenet.control.phases import Phase, StepResult
from tilenet.coordinator.array_runtime import ArrayRuntime
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.recording import Recorder
from tilenet.coordinator.sending import SendReport
from tilenet.coordinator.step_events import emit_step
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient
from tilenet.regions import RegionId
from tilenet.tracking.base import ObjectTracker, TrackingState, TrackSample

__all__ = ["Coordinator", "RunOutcome", "SendReport"]


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """How a run ended.

    ``phase`` the controller's final phase; ``reached`` True iff REACHED;
    ``time_s`` loop seconds from the first tick to the end; ``path`` the
    confirmed regions in order; ``reason`` a sentence for people;
    ``dead_tiles`` the tiles declared dead; ``ticks``, ``commands_sent``,
    ``refusals`` (material policy) and ``material`` (decisions by action) count
    since the :class:`Coordinator` was made, across repeated :meth:`~Coordinator.run` calls.
    """

    phase: Phase
    reached: bool
    time_s: float
    path: tuple[RegionId, ...]
    reason: str
    dead_tiles: tuple[TileIndex, ...]
    ticks: int
    commands_sent: int
    refusals: int
    material: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return {
            "phase": self.phase.value,
            "reached": self.reached,
            "time_s": self.time_s,
            "path": [str(r) for r in self.path],
            "reason": self.reason,
            "dead_tiles": [list(t) for t in self.dead_tiles],
            "ticks": self.ticks,
            "commands_sent": self.commands_sent,
            "refusals": self.refusals,
            "material": dict(self.material),
        }


class Coordinator(ArrayRuntime[StepResult, RunOutcome]):
    """Runs ``controller`` against the array behind ``client``; see the module docstring.

    ``geometry`` is the array's (its rows/cols must match the controller's
    partition); mounting yaws and the strain margin are refreshed from the
    array at setup. ``events`` is the sink everything is emitted on (default: a
    new one that logs with structlog); ``recorder`` (optional) is subscribed to
    it. ``on_tick`` (optional) is awaited after every tick with the step result
    (the simulator hooks its progress display there). ``link_poll_s`` is the
    shortest period (loop s) between link polls during a run (None: links are
    judged at discovery only).
    """

    def __init__(
        self,
        client: ArrayClient,
        tracker: ObjectTracker,
        controller: ObjectController,
        geometry: ArrayGeometry,
        *,
        recorder: Recorder | None = None,
        events: EventSink | None = None,
        on_tick: Callable[[StepResult], Awaitable[None]] | None = None,
        link_poll_s: float | None = 1.0,
    ) -> None:
        if (geometry.rows, geometry.cols) != controller.shape:
            raise ValueError(
                f"geometry is {geometry.rows}×{geometry.cols} but the controller's array is "
                f"{controller.shape[0]}×{controller.shape[1]}"
            )
        super().__init__(
            client,
            geometry,
            controller.config,
            recorder=recorder,
            events=events,
            on_tick=on_tick,
            link_poll_s=link_poll_s,
        )
        self.tracker = tracker
        self.controller = controller
        self.path: list[RegionId] = []
        self._last_track_time: float | None = None

    # ------------------------------------------------------------------ the control part

    def _finished(self, result: StepResult) -> bool:
        return result.done

    def _tracking_ended(self, result: StepResult) -> bool:
        return self.tracker.closed and result.state.phase is Phase.TRACKING_LOST

    def _outcome(self, elapsed: float, timed_out: bool) -> RunOutcome:
        phase = self.controller.phase
        final = final_reason(self.controller, phase)
        if final is not None:
            reason = final
        elif self._tracker_ended:
            reason = f"the tracker ended ({self.tracker.name}) while {phase.value}"
        elif timed_out:
            reason = f"time limit: still {phase.value} after {elapsed:.1f} s"
        elif self._stop_requested:
            reason = f"stop requested in {phase.value}"
        else:
            reason = f"stopped in {phase.value}"
        outcome = RunOutcome(
            phase=phase,
            reached=phase is Phase.REACHED,
            time_s=elapsed,
            path=tuple(self.path),
            reason=reason,
            dead_tiles=tuple(sorted(self.dead)),
            ticks=self.ticks,
            commands_sent=self.commands_sent,
            refusals=self.refusals,
            material=dict(self.material_counts),
        )
        self.events.emit(EventKind.OUTCOME, asyncio.get_running_loop().time(), **outcome.to_dict())
        return outcome

    # ------------------------------------------------------------------ the control tick

    def tick(self, now: float) -> StepResult:
        """One controller step at loop time ``now`` (no I/O); emits what it did."""
        ctl = self.controller
        if self.liveness.take_changed():
            self._planning_around(ctl.set_faults(self.dead, self.dead_links, now=now), now)
        sample = self.tracker.latest()
        tracking = self.tracker.state(now)
        result = ctl.step(now, sample, tracking)
        self.ticks += 1
        self._emit_step(result, sample, tracking, now)
        return result

    def _emit_step(
        self, result: StepResult, sample: TrackSample | None, tracking: TrackingState, now: float
    ) -> None:
        self._last_track_time = emit_step(
            self.events, result, sample, tracking, now, self.path, self._last_track_time
        )
