"""Watching a run: a live and replayable view of the array, the sheet and the objects.

One code path: a run's *records* (the coordinator's events as a recorder
stores them, plus the view feeds' own kinds, :mod:`tilenet.viewer.records`)
go through a :class:`~tilenet.viewer.scene.Scene`, which logs entity values
(:mod:`tilenet.viewer.entities`) on a backend — Rerun
(:mod:`tilenet.viewer.rerun_backend`, the ``viewer`` extra), animation
frames (:mod:`tilenet.viewer.animation`, matplotlib) or memory (tests). Live,
a :class:`~tilenet.viewer.tap.ViewTap` feeds the scene and the recording at
once; replayed, :func:`~tilenet.viewer.records.read_recording` does. This
package never imports ``sim``: the simulator's feed (plates, objects, sheet)
is :mod:`sim.viewer_feed`. See ``docs/viewer.md``.
"""

from tilenet.viewer.entities import MemoryBackend, ViewBackend
from tilenet.viewer.pacing import WallClockPacer
from tilenet.viewer.records import Record, RecordingError, read_recording
from tilenet.viewer.scene import DEFAULT_OBJECT_KEY, Scene
from tilenet.viewer.tap import ViewTap

__all__ = [
    "DEFAULT_OBJECT_KEY",
    "MemoryBackend",
    "Record",
    "RecordingError",
    "Scene",
    "ViewBackend",
    "ViewTap",
    "WallClockPacer",
    "read_recording",
]
