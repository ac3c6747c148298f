"""The coordinator runtime: tracker + controller + array, per tick.

Modules: ``runtime`` (:class:`Coordinator`, :class:`RunOutcome`), ``links``
(link liveness from NeighbourReports: :func:`link_verdicts`), ``recording``
(:class:`RunRecorder`, JSON lines), ``dry_run`` (plan and validate without
moving: :func:`validate_route`, :func:`dry_run`).
"""

from tilenet.coordinator.dry_run import (
    DryRunReport,
    PlanReport,
    TransitionCheck,
    dry_run,
    validate_route,
)
from tilenet.coordinator.links import GridLink, link_poll_period_s, link_verdicts
from tilenet.coordinator.recording import (
    RUN_FORMAT,
    McapRecorder,
    Recorder,
    RunRecorder,
    open_recorder,
    read_mcap_run,
    read_run,
)
from tilenet.coordinator.runtime import Coordinator, RunOutcome, SendReport

__all__ = [
    "RUN_FORMAT",
    "Coordinator",
    "DryRunReport",
    "GridLink",
    "McapRecorder",
    "PlanReport",
    "Recorder",
    "RunOutcome",
    "RunRecorder",
    "SendReport",
    "TransitionCheck",
    "dry_run",
    "link_poll_period_s",
    "link_verdicts",
    "open_recorder",
    "read_mcap_run",
    "read_run",
    "validate_route",
]
