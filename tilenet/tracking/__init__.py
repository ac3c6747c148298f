"""Object tracking: where the manipulated object is, in the array frame.

Modules: ``base`` (the :class:`ObjectTracker` interface, :class:`TrackSample`,
:class:`TrackingState`); NatNet, sans-I/O: ``natnet_types`` (message values and
the per-version frame layout), ``natnet_reader``, ``natnet_frame`` (frames),
``natnet_packets`` (every message, the parser's entry point),
``natnet_session`` (version learning); ``natnet_config`` (client settings and
``natnet://`` URLs), ``natnet`` (the OptiTrack client on asyncio UDP);
``mocap_frame`` (Motive's axes and units ↔ the array frame), ``calibration``
(the mocap → array transform), ``replay`` (JSON-lines recordings), ``url``
(trackers by URL), ``errors``. The simulator's ground-truth tracker is
``sim.tracking``; its simulated Motive is ``sim.motive``.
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
    MocapCalibrationError,
    NatNetParseError,
    RecordingFormatError,
    TrackerClosedError,
    TrackerUrlError,
    TrackingError,
)
from tilenet.tracking.mocap_frame import MotiveFrame
from tilenet.tracking.natnet import NatNetClient, NatNetConfig, NatNetStats, parse_natnet_url
from tilenet.tracking.replay import ReplayTracker, TrackRecorder, read_track
from tilenet.tracking.url import tracker_from_url

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "CalibrationError",
    "CalibrationResult",
    "MocapCalibrationError",
    "MotiveFrame",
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
