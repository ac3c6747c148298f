"""Coupling a source of plate poses to the surface physics on the event loop's clock.

:class:`SurfaceLoop`'s task (:meth:`SurfaceLoop.run`) wakes every
``1 / pose_rate_hz`` s (default 100 Hz), steps the physics in fixed ``dt``
steps (default 1 ms) up to the loop time *with the previous poses held*, then
reads the new plate poses from the source and sets them. Reading the object
(:meth:`SurfaceLoop.true_pose`, the :class:`~sim.tracking.GroundTruthTracker`'s
``state_fn``) first steps the physics up to "now" too, so the tracker sees the
object at the loop time it samples, not at the last pose update. Physics time
``t`` is loop time minus the loop time at start, quantised to whole steps.
Feeding poses at 100–200 Hz rather than every 1 kHz step is deliberate: a pose
update is the expensive part of :class:`~sim.physics.Surface25D` (0.4–0.8 ms).

Frames and units: array frame (x east, y north, z up, origin at the array
centre), mm, s; poses (δ rad, φ rad, r mm) with δ in the array frame.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable, Mapping

import numpy as np
import numpy.typing as npt

from sim.physics import DEFAULT_OBJECT, ObjectState, SurfacePhysics

__all__ = ["ClosedLoopError", "PoseSource", "SurfaceLoop"]

FloatArray = npt.NDArray[np.float64]
#: The plate poses now, (rows, cols, 3) of (δ rad, φ rad, r mm), array frame.
PoseSource = Callable[[], FloatArray]
#: Called at every record time with (physics time s, every object's state by id).
RecordHook = Callable[[float, Mapping[int, ObjectState]], None]


class ClosedLoopError(ValueError):
    """A run that cannot be set up: ``field`` names the bad setting, ``expected``
    what would be accepted and ``got`` what arrived."""

    def __init__(self, field: str, expected: str, got: object) -> None:
        self.field, self.expected, self.got = field, expected, got
        super().__init__(f"{field}: expected {expected}, got {got!r}")


class SurfaceLoop:
    """Drive ``physics`` from ``poses()`` on the loop clock (see the module docstring).

    ``poses()`` returns the plate poses now, (rows, cols, 3) of (δ rad, φ rad,
    r mm) in the array frame — the motors' true state, not a command.
    ``pose_rate_hz``: how often poses are read and set (Hz); ``dt``: the
    physics step (s); ``record_hz``: how often the object's position is
    appended to :attr:`trajectory` (Hz, 0: never) — the default object's
    (:data:`~sim.physics.DEFAULT_OBJECT`), when there is one — and ``on_record``
    (optional) is handed every object's state at those times (several objects).
    """

    def __init__(
        self,
        physics: SurfacePhysics,
        poses: PoseSource,
        *,
        pose_rate_hz: float = 100.0,
        dt: float = 1e-3,
        record_hz: float = 20.0,
        on_record: RecordHook | None = None,
    ) -> None:
        if not (math.isfinite(pose_rate_hz) and pose_rate_hz > 0):
            raise ClosedLoopError("pose_rate_hz", "a rate > 0 Hz", pose_rate_hz)
        if not (math.isfinite(dt) and 0 < dt <= 1.0 / pose_rate_hz):
            raise ClosedLoopError("dt", f"a step in (0, {1.0 / pose_rate_hz:g}] s", dt)
        if not (math.isfinite(record_hz) and record_hz >= 0):
            raise ClosedLoopError("record_hz", "a rate >= 0 Hz", record_hz)
        self.physics = physics
        self.poses = poses
        self.pose_period = 1.0 / pose_rate_hz
        self.dt = float(dt)
        self.record_period = 1.0 / record_hz if record_hz > 0 else math.inf
        self.on_record = on_record
        self._t0: float | None = None
        self._steps = 0
        self._next_record = 0.0
        #: (t s since start, x, y, z mm) of the object, every ``1 / record_hz`` s.
        self.trajectory: list[tuple[float, float, float, float]] = []
        #: Pose updates set so far.
        self.pose_updates = 0

    @property
    def started(self) -> bool:
        return self._t0 is not None

    @property
    def t0(self) -> float:
        """Loop time (s) that physics time 0 corresponds to."""
        if self._t0 is None:
            raise RuntimeError("SurfaceLoop has not started: call start() or run() first")
        return self._t0

    def start(self, now: float | None = None) -> None:
        """Anchor physics time 0 at loop time ``now`` (default: the loop's time) and
        set the first poses. Idempotent."""
        if self._t0 is not None:
            return
        self._t0 = asyncio.get_running_loop().time() if now is None else float(now)
        self._steps = round(self.physics.time / self.dt)
        self._set_poses()
        self._record()

    def advance(self, now: float) -> None:
        """Step the physics (poses held) up to loop time ``now``, in whole steps."""
        target = math.floor((now - self.t0) / self.dt + 1e-9)
        while self._steps < target:
            self.physics.step(self.dt)
            self._steps += 1
            if self._steps * self.dt >= self._next_record - 1e-9:
                self._record()

    def _record(self) -> None:
        t = self._steps * self.dt
        if self.on_record is not None:
            self.on_record(t, self.physics.objects())
        if DEFAULT_OBJECT in self.physics.object_ids():
            p = self.physics.object_state().position
            self.trajectory.append((round(t, 9), float(p[0]), float(p[1]), float(p[2])))
        self._next_record = t + self.record_period

    def _set_poses(self) -> None:
        self.physics.set_plate_poses(self.poses())
        self.pose_updates += 1

    def update(self, now: float) -> None:
        """One pose update at loop time ``now``: catch the physics up, then set poses."""
        self.advance(now)
        self._set_poses()

    def true_pose(self) -> tuple[float, float, float]:
        """The object's true (x, y, z) mm at the loop's current time (a tracker's
        ``state_fn``: a :data:`~sim.tracking.TruePose`, always visible)."""
        self.advance(asyncio.get_running_loop().time())
        p = self.physics.object_state().position
        return (float(p[0]), float(p[1]), float(p[2]))

    def true_pose_of(self, object_id: int) -> tuple[float, float, float] | None:
        """Object ``object_id``'s true (x, y, z) mm now, or None when it is not on
        the surface (not yet placed, or removed): a tracker then reports it lost."""
        self.advance(asyncio.get_running_loop().time())
        if object_id not in self.physics.object_ids():
            return None
        p = self.physics.object_state(object_id).position
        return (float(p[0]), float(p[1]), float(p[2]))

    async def run(self) -> None:
        """Feed poses every ``pose_period`` until cancelled (never returns)."""
        loop = asyncio.get_running_loop()
        self.start()
        deadline = self.t0
        while True:
            deadline += self.pose_period
            delay = deadline - loop.time()
            if delay < 0:  # behind (real time on a slow machine): skip, never burst
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(delay)
            self.update(loop.time())

    @contextlib.asynccontextmanager
    async def feeding(self) -> AsyncIterator[float]:
        """Start (physics time 0 now, unless started already) and feed poses in a
        task (:meth:`run`) for the body of the ``async with``, which gets the loop
        time of physics time 0 (:attr:`t0`, s); the task is cancelled after it."""
        async with asyncio.TaskGroup() as tg:
            self.start()
            feeder = tg.create_task(self.run(), name="surface physics")
            try:
                yield self.t0
            finally:
                feeder.cancel()
