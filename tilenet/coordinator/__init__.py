"""The coordinator runtime: tracker + controller + array, per tick.

Modules: ``array_runtime`` (:class:`ArrayRuntime`: the run loop, polls,
sending and safe hold, whatever is controlled), ``runtime`` (:class:`Coordinator`,
:class:`RunOutcome`: one object's control tick), ``step_events`` (a controller
step's events), ``lifecycle`` (setup and discovery, safe hold),
``sending`` (:class:`Sender`: what changed, the material check, the exchange),
``liveness`` (dead tiles and links), ``links`` (link verdicts from
NeighbourReports: :func:`link_verdicts`), ``events`` (:class:`EventSink`: the
one place everything that happens is emitted), ``recording``
(:class:`RunRecorder`, JSON lines and MCAP), ``dry_run`` (plan and validate
without moving: :func:`validate_route`, :func:`dry_run`).
"""

from tilenet.coordinator.array_runtime import ArrayRuntime
from tilenet.coordinator.dry_run import (
    DryRunReport,
    PlanReport,
    TransitionCheck,
    dry_run,
    validate_route,
)
from tilenet.coordinator.events import EVENTS, Event, EventKind, EventSink, EventSpec
from tilenet.coordinator.links import GridLink, link_poll_period_s, link_verdicts
from tilenet.coordinator.liveness import Liveness
from tilenet.coordinator.recording import (
    RUN_FORMAT,
    McapRecorder,
    Recorder,
    RunRecorder,
    open_recorder,
    read_mcap_run,
    read_run,
)
from tilenet.coordinator.runtime import Coordinator, RunOutcome
from tilenet.coordinator.sending import Sender, SendReport

__all__ = [
    "EVENTS",
    "RUN_FORMAT",
    "ArrayRuntime",
    "Coordinator",
    "DryRunReport",
    "Event",
    "EventKind",
    "EventSink",
    "EventSpec",
    "GridLink",
    "Liveness",
    "McapRecorder",
    "PlanReport",
    "Recorder",
    "RunOutcome",
    "RunRecorder",
    "SendReport",
    "Sender",
    "TransitionCheck",
    "dry_run",
    "link_poll_period_s",
    "link_verdicts",
    "open_recorder",
    "read_mcap_run",
    "read_run",
    "validate_route",
]
