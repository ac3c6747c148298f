"""Trackers named by URL, as ``tilenet run --tracker URL`` takes them.

* ``natnet://HOST[:PORT]?...`` — :class:`~tilenet.tracking.natnet.NatNetClient`
  (options in :func:`~tilenet.tracking.natnet.parse_natnet_url`);
* ``replay:PATH[?speed=1.0|fast]`` or ``replay:///abs/path`` — a recording
  replayed by :class:`~tilenet.tracking.replay.ReplayTracker`.

The simulator's ground truth needs the physics, so ``sim`` builds it directly.
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

from tilenet.tracking.base import ObjectTracker
from tilenet.tracking.calibration import RigidTransform
from tilenet.tracking.errors import TrackerUrlError
from tilenet.tracking.natnet import NatNetClient
from tilenet.tracking.replay import ReplayTracker

__all__ = ["tracker_from_url"]


def tracker_from_url(
    url: str, *, object_id: int = 1, array_from_mocap: RigidTransform | None = None
) -> ObjectTracker:
    """Build (not start) the tracker ``url`` names; enter it with ``async with``."""
    parts = urlsplit(url)
    if parts.scheme == "natnet":
        return NatNetClient.from_url(url, object_id, array_from_mocap=array_from_mocap)
    if parts.scheme == "replay":
        path = (parts.netloc + parts.path) if parts.netloc else parts.path
        if not path:
            raise TrackerUrlError(url, "path", "the recording's path", path)
        query = parse_qs(parts.query)
        speed_raw = query.pop("speed", ["1.0"])[-1]
        if query:
            raise TrackerUrlError(url, "query", "only 'speed'", sorted(query))
        speed: float | None
        if speed_raw == "fast":
            speed = None
        else:
            try:
                speed = float(speed_raw)
            except ValueError:
                raise TrackerUrlError(url, "speed", "a factor > 0 or 'fast'", speed_raw) from None
            if not speed > 0:
                raise TrackerUrlError(url, "speed", "a factor > 0 or 'fast'", speed_raw)
        return ReplayTracker(path, speed=speed)
    raise TrackerUrlError(url, "scheme", "'natnet' or 'replay'", parts.scheme)
