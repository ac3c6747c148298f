"""Object tracking: where the manipulated object is, in the array frame.

Modules: ``base`` (the :class:`ObjectTracker` interface, :class:`TrackSample`,
:class:`TrackingState`), ``natnet_packets`` (sans-I/O NatNet parser/encoder),
``natnet`` (the OptiTrack client on asyncio UDP), ``replay`` (JSON-lines
recordings), ``calibration`` (mocap → array transform), ``url`` (trackers by
URL), ``errors``. The simulator's ground-truth tracker is ``sim.tracking``.
"""

from tilenet.tracking.base import DEFAULT_TIMEOUT_S, ObjectTracker, TrackingState, TrackSample
from tilenet.tracking.calibration import (
    CalibrationResult,
    RigidTransform,
    average_position,
    calibrate,
    load_transform,
)
from tilenet.tracking.errors import (
    CalibrationError,
    NatNetParseError,
    RecordingFormatError,
    TrackerClosedError,
    TrackerUrlError,
    TrackingError,
)
from tilenet.tracking.natnet import NatNetClient, NatNetConfig, NatNetStats, parse_natnet_url
from tilenet.tracking.replay import ReplayTracker, TrackRecorder, read_track
from tilenet.tracking.url import tracker_from_url

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "CalibrationError",
    "CalibrationResult",
    "NatNetClient",
    "NatNetConfig",
    "NatNetParseError",
    "NatNetStats",
    "ObjectTracker",
    "RecordingFormatError",
    "ReplayTracker",
    "RigidTransform",
    "TrackRecorder",
    "TrackSample",
    "TrackerClosedError",
    "TrackerUrlError",
    "TrackingError",
    "TrackingState",
    "average_position",
    "calibrate",
    "load_transform",
    "parse_natnet_url",
    "read_track",
    "tracker_from_url",
]
