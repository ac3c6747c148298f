"""Errors of the tracking package.

Class tree::

    TrackingError                 base of everything raised by tilenet.tracking
    ├── TrackerClosedError        sample() after close, or a replay that ran out
    ├── TrackerUrlError           a tracker URL that cannot be understood
    ├── NatNetParseError          one NatNet packet that is not what the protocol says
    ├── RecordingFormatError      a track recording with a malformed line
    └── MocapCalibrationError     too few or degenerate mocap → array calibration points

Scenarios: a truncated UDP datagram from Motive raises :class:`NatNetParseError`
inside the client, which counts it and keeps going (the caller never sees it);
``natnet://host?mode=broadcast`` raises :class:`TrackerUrlError` naming the
field; a hand-edited recording with ``"x": "abc"`` on line 12 raises
:class:`RecordingFormatError` with ``line=12``; three collinear calibration
markers raise :class:`MocapCalibrationError`.

``MocapCalibrationError`` was called ``CalibrationError``; that name stays as an
alias (the same class) so existing ``except`` clauses keep working, but it is
easily confused with ``tilenet.motor_driver.CalibrationError`` (a motor's
encoder calibration), hence the new name.
"""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "MocapCalibrationError",
    "NatNetParseError",
    "RecordingFormatError",
    "TrackerClosedError",
    "TrackerUrlError",
    "TrackingError",
]


class TrackingError(Exception):
    """Base of every error raised by :mod:`tilenet.tracking`."""


class TrackerClosedError(TrackingError):
    """The tracker will produce no more samples.

    ``reason`` is ``"closed"`` (someone called ``close()``), ``"not started"``
    (used outside ``async with``) or ``"end of recording"`` (a replay ran out).
    """

    def __init__(self, tracker: str, reason: str) -> None:
        self.tracker = tracker
        self.reason = reason
        super().__init__(f"{tracker}: no more samples ({reason})")


class TrackerUrlError(TrackingError):
    """A tracker URL could not be understood. ``field`` names the offending part."""

    def __init__(self, url: str, field: str, expected: str, got: object) -> None:
        self.url = url
        self.field = field
        self.expected = expected
        self.got = got
        super().__init__(f"tracker URL {url!r}: {field}: expected {expected}, got {got!r}")


class NatNetParseError(TrackingError):
    """A NatNet packet does not follow the protocol.

    ``offset`` is the byte offset in the packet (header included) where parsing
    failed, ``section`` what was being read, ``expected``/``got`` the details.
    """

    def __init__(self, section: str, offset: int, expected: str, got: object) -> None:
        self.section = section
        self.offset = offset
        self.expected = expected
        self.got = got
        super().__init__(f"NatNet {section} at byte {offset}: expected {expected}, got {got}")


class RecordingFormatError(TrackingError):
    """A track recording line is malformed. ``line`` is 1-based."""

    def __init__(self, path: str, line: int, expected: str, got: object) -> None:
        self.path = path
        self.line = line
        self.expected = expected
        self.got = got
        super().__init__(f"{path}:{line}: expected {expected}, got {got!r}")


class MocapCalibrationError(TrackingError):
    """The mocap → array calibration points (or file) cannot determine a transform."""

    def __init__(self, expected: str, got: object) -> None:
        self.expected = expected
        self.got = got
        super().__init__(f"mocap calibration: expected {expected}, got {got}")


#: The former name of :class:`MocapCalibrationError` (the same class).
CalibrationError = MocapCalibrationError
