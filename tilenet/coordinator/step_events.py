"""The events of one controller step: phase changes, region entries, track, state.

Shared by the one-object :class:`~tilenet.coordinator.runtime.Coordinator` and
the several-object :class:`~tilenet.coordinator.fleet.FleetCoordinator`, which
emits them on a sink bound to the object (``object=<id>`` on every record).
"""

from __future__ import annotations

from tilenet.control.phases import StepResult
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.regions import RegionId
from tilenet.tracking.base import TrackingState, TrackSample

__all__ = ["emit_step"]


def emit_step(
    events: EventSink,
    result: StepResult,
    sample: TrackSample | None,
    tracking: TrackingState,
    now: float,
    path: list[RegionId],
    last_track_time: float | None,
) -> float | None:
    """Emit ``result``'s events on ``events``, append each newly confirmed region to
    ``path``, and a ``track`` event when ``sample`` is newer than ``last_track_time``
    (loop s). Returns the time of the newest sample emitted."""
    for ch in result.changes:
        events.emit(
            EventKind.PHASE,
            ch.time,
            old=ch.old.value,
            new=ch.new.value,
            trigger=ch.event.value,
            detail=ch.detail,
        )
    for e in result.entries:
        if not path or path[-1] != e.region:
            path.append(e.region)
        events.emit(
            EventKind.REGION_ENTERED,
            e.time,
            region=str(e.region),
            previous=None if e.previous is None else str(e.previous),
            replanned=e.replanned,
            reason=e.reason,
            path=[str(r) for r in e.path],
        )
    if sample is not None and sample.time != last_track_time:
        last_track_time = sample.time
        events.emit(
            EventKind.TRACK, sample.time, x=sample.x, y=sample.y, z=sample.z, valid=sample.valid
        )
    st = result.state
    events.emit(
        EventKind.STATE,
        now,
        phase=st.phase.value,
        region=None if st.region is None else str(st.region),
        next=None if st.next_region is None else str(st.next_region),
        time_in_region=st.time_in_region,
        moving=st.moving,
        tracking=tracking.value,
        label=result.commands.label,
    )
    return last_track_time
