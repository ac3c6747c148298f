"""Moves waiting on a time or a Commit: a committed move's start, a staged pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tilenet.aliases import Pose

__all__ = ["PendingStart", "Staged"]


@dataclass(slots=True)
class PendingStart:
    """A committed move waiting for its start time (loop s)."""

    start: float
    theta: np.ndarray
    pose: Pose


@dataclass(slots=True)
class Staged:
    """A pose staged for batch ``batch`` (θ rad, tile frame), waiting for its Commit."""

    batch: int
    theta: np.ndarray
    pose: Pose
    saturated: bool
