"""Live input to the viewer: a run's events and the view feeds' records, as records.

:class:`ViewTap` is where a live run meets the :class:`~tilenet.viewer.scene.Scene`:

* subscribed to the coordinator's :class:`~tilenet.coordinator.EventSink`
  (:meth:`ViewTap.attach`), it hands every event to the scene as the record a
  recorder stores (:meth:`~tilenet.coordinator.Event.record`);
* it is a :class:`~tilenet.coordinator.Recorder` for the feeds' own records
  (the simulator's plates, objects and sheet; the link counters): each
  :meth:`ViewTap.write` goes to the run's recorder, if any, *and* to the scene,
  so the recording holds everything the live view showed;
* every ``link_period_s`` of event time it samples the host session's counters
  (requests sent, retransmissions, replies, …) as a ``link`` record.

Fields reach the scene as a replay reads them back (:func:`~tilenet.viewer.records.json_safe`):
the live picture and the replayed one are made from the same values.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from firmware_proto.session import SessionStats
from tilenet.coordinator.events import Event, EventSink
from tilenet.coordinator.recording import Recorder
from tilenet.viewer.records import Record, json_safe
from tilenet.viewer.scene import Scene

__all__ = ["ViewTap"]


class ViewTap:
    """Events and feed records → ``scene`` (and ``recorder``); see the module docstring.

    ``stats`` returns the host session's counters (None: no ``link`` records);
    ``link_period_s`` is the least event time between two ``link`` records (s).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        recorder: Recorder | None = None,
        stats: Callable[[], SessionStats] | None = None,
        link_period_s: float = 0.2,
    ) -> None:
        self.scene = scene
        self.recorder = recorder
        self.stats = stats
        self.link_period_s = link_period_s
        self._link_t = -math.inf
        self._unsubscribe: list[Callable[[], None]] = []

    def attach(self, events: EventSink) -> None:
        """Receive every event ``events`` emits from now on (until :meth:`detach`)."""
        self._unsubscribe.append(events.subscribe(self.on_event))

    def detach(self) -> None:
        """Stop receiving events."""
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        self._unsubscribe.clear()

    def on_event(self, event: Event) -> None:
        """An event subscriber: the event as its record, then the link counters if due."""
        kind, fields = event.record()
        self.scene.handle(Record(kind, event.t, json_safe(fields)))
        self._sample_link(event.t)

    def write(self, kind: str, t: float | None, **fields: Any) -> None:
        """A feed's record: to the recorder (if any) and to the scene."""
        if self.recorder is not None:
            self.recorder.write(kind, t, **fields)
        self.scene.handle(Record(kind, t, json_safe(fields)))

    def _sample_link(self, t: float) -> None:
        if self.stats is None or t - self._link_t < self.link_period_s:
            return
        self._link_t = t
        self.write("link", t, **dataclasses.asdict(self.stats()))

    def close(self) -> None:
        """Detach and flush the scene's backend (the recorder is its owner's to close)."""
        self.detach()
        self.scene.backend.flush()
