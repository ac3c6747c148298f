"""Simulated object tracking: ground truth with noise, latency and dropouts, and a
fake Motive server that streams real NatNet packets.

:class:`GroundTruthTracker` samples a callable returning the true object pose at
``rate_hz`` on the loop clock, delays it by ``latency_s`` (a delay line: the
sample published at time t is the truth captured at the latest tick ≤ t −
latency), adds seeded Gaussian noise, and can simulate tracking loss over
intervals — either as samples flagged invalid (what Motive does when a body is
occluded) or as silence (a cable pulled; the tracker's state goes STALE).

What it does not model: Motive's rigid-body solver (noise is white and
independent per axis), marker swaps, jitter in the frame period, or the
correlation between speed and error.

:class:`FakeMotiveServer` and :func:`motive_body_from_array` now live in
:mod:`sim.motive` (with :class:`~sim.motive.SimulatedMotive`, the NatNet server
they are built on) and are re-exported here for existing callers.
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from collections.abc import Callable, Coroutine, Sequence
from typing import Any, Literal

import numpy as np

from sim.motive import FakeMotiveServer, motive_body_from_array
from tilenet.tracking.base import DEFAULT_TIMEOUT_S, ObjectTracker, TrackSample

__all__ = [
    "FakeMotiveServer",
    "GroundTruthTracker",
    "TruePose",
    "motive_body_from_array",
]

#: What ``state_fn`` returns: (x, y, z) or (x, y, z, yaw) in mm / rad, array
#: frame; None when the object is not there to be seen.
TruePose = Sequence[float] | None

DropoutMode = Literal["invalid", "silent"]


class GroundTruthTracker(ObjectTracker):
    """An :class:`ObjectTracker` over the simulator's true object pose.

    ``state_fn()`` → :data:`TruePose` (mm, rad, array frame). ``noise_mm``: std
    of the Gaussian noise on each of x, y, z (mm); ``noise_yaw``: on yaw (rad).
    ``latency_s``: delay (s) between capture and publication. ``rate_hz``:
    frame rate. ``seed``: for the noise. ``dropouts``: ``(start, end)`` loop
    times in s relative to the tracker's start during which tracking is lost;
    ``dropout_mode`` says how that looks ("invalid" samples, or "silent").
    """

    def __init__(
        self,
        state_fn: Callable[[], TruePose],
        *,
        noise_mm: float = 0.0,
        noise_yaw: float = 0.0,
        latency_s: float = 0.0,
        rate_hz: float = 120.0,
        seed: int | None = None,
        object_id: int = 0,
        dropouts: Sequence[tuple[float, float]] = (),
        dropout_mode: DropoutMode = "invalid",
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        super().__init__(name=f"ground truth {object_id}", timeout_s=timeout_s)
        if not noise_mm >= 0 or not noise_yaw >= 0:
            raise ValueError(f"noise must be ≥ 0, got {noise_mm!r} mm, {noise_yaw!r} rad")
        if not latency_s >= 0:
            raise ValueError(f"latency_s must be ≥ 0 s, got {latency_s!r}")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        for start, end in dropouts:
            if not end > start:
                raise ValueError(f"dropout interval must have end > start, got ({start}, {end})")
        self.state_fn = state_fn
        self.noise_mm = float(noise_mm)
        self.noise_yaw = float(noise_yaw)
        self.latency_s = float(latency_s)
        self.period_s = 1.0 / rate_hz
        self.object_id = object_id
        self._rng = np.random.default_rng(seed)
        self._dropouts: list[tuple[float, float, DropoutMode]] = [
            (float(a), float(b), dropout_mode) for a, b in dropouts
        ]
        self._t0 = 0.0
        self._line: deque[tuple[float, TruePose]] = deque()

    def drop_out(self, duration_s: float, *, mode: DropoutMode = "invalid") -> None:
        """Lose tracking from now for ``duration_s`` seconds (loop clock)."""
        now = asyncio.get_running_loop().time() - self._t0
        self._dropouts.append((now, now + duration_s, mode))

    def _dropout_at(self, t_rel: float) -> DropoutMode | None:
        for start, end, mode in self._dropouts:
            if start <= t_rel < end:
                return mode
        return None

    async def _open(self) -> None:
        self._t0 = asyncio.get_running_loop().time()

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        return [self._pump()]

    async def _pump(self) -> None:
        loop = asyncio.get_running_loop()
        tick = 0
        while True:
            now = loop.time()
            self._line.append((now, self.state_fn()))
            # 1 ns slack: tick times are sums of floats, the latency an exact multiple.
            cutoff = now - self.latency_s + 1e-9
            while len(self._line) > 1 and self._line[1][0] <= cutoff:
                self._line.popleft()
            captured, pose = self._line[0]
            if captured <= cutoff:
                self._emit(now, captured, pose)
            tick += 1
            await asyncio.sleep(max(0.0, self._t0 + tick * self.period_s - loop.time()))

    def _emit(self, now: float, captured: float, pose: TruePose) -> None:
        mode = self._dropout_at(now - self._t0)
        if mode == "silent":
            return
        if mode == "invalid" or pose is None:
            self._publish(TrackSample.lost(now, object_id=self.object_id, source_time=captured))
            return
        if len(pose) not in (3, 4):
            raise ValueError(f"state_fn must return (x, y, z[, yaw]) or None, got {pose!r}")
        noise = self._rng.normal(0.0, self.noise_mm, 3) if self.noise_mm else np.zeros(3)
        yaw: float | None = None
        if len(pose) == 4:
            yaw = float(pose[3])
            if self.noise_yaw:
                yaw += float(self._rng.normal(0.0, self.noise_yaw))
        self._publish(
            TrackSample(
                time=now,
                x=float(pose[0]) + float(noise[0]),
                y=float(pose[1]) + float(noise[1]),
                z=float(pose[2]) + float(noise[2]),
                yaw=yaw,
                source_time=captured,
                object_id=self.object_id,
            )
        )
