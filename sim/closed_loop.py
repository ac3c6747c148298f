"""The closed-loop simulation: coordinator, tile agents, simulated bus and surface physics.

Theory of operation
-------------------
Two layers:

* :class:`SurfaceLoop` couples any source of plate poses to a
  :class:`~sim.physics.SurfacePhysics` on the event loop's clock. Its task
  (:meth:`SurfaceLoop.run`) wakes every ``1 / pose_rate_hz`` s (default
  100 Hz), steps the physics in fixed ``dt`` steps (default 1 ms) up to the
  loop time *with the previous poses held*, then reads the new plate poses
  from the source and sets them. Reading the object (:meth:`SurfaceLoop.true_pose`,
  the :class:`~sim.tracking.GroundTruthTracker`'s ``state_fn``) first steps
  the physics up to "now" too, so the tracker sees the object at the loop
  time it samples, not at the last pose update. Physics time ``t`` is loop time
  minus the loop time at start, quantised to whole steps. Feeding poses at
  100–200 Hz rather than every 1 kHz step is deliberate: a pose update is the
  expensive part of :class:`~sim.physics.Surface25D` (0.4–0.8 ms).
* :func:`run_closed_loop` builds a whole run — a :class:`~sim.virtual_array.VirtualArray`
  (real tile agents on the simulated bus, motors in one bank), a
  :class:`~tilenet.coordinator.Coordinator` on a :class:`~firmware_proto.session.HostSession`
  over the array's USB link (it talks to the tiles only through the wire
  protocol), a :class:`SurfaceLoop` fed with the motors' *true* joint angles
  through forward kinematics (:meth:`VirtualArray.poses`, array frame) and a
  :class:`~sim.tracking.GroundTruthTracker` on the physics object — all under one
  ``TaskGroup``. A run is a list of *legs* (one target each); a cyclic task is
  several legs. Between legs the coordinator leaves the tiles in safe hold and
  the controller is given the next target.

Determinism: in virtual time (:func:`simulate` with ``realtime=False``, a
``looptime`` loop) every clock is the loop's and every random draw is seeded
from :attr:`SimRunSpec.seed`, so the same spec gives the same trajectory.
With ``realtime=True`` the same code runs on the wall clock (scheduling jitter
then changes the details).

Frames and units: array frame (x east, y north, z up, origin at the array
centre), mm, s; poses (δ rad, φ rad, r mm) with δ in the array frame.
"""

from __future__ import annotations

import asyncio
import io
import json
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from firmware_proto.session import HostSession
from sim.physics import ObjectKind, ObjectSpec, SurfacePhysics, object_spec
from sim.physics.backends import PHYSICS_BACKENDS, backend_available, make_physics
from sim.tracking import GroundTruthTracker
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from sim.virtual_time import run_virtual
from tilenet.control import Controller, ControllerConfig, StepResult
from tilenet.coordinator import Coordinator, RunRecorder
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.regions import RegionId, RegionPartition

__all__ = [
    "PHYSICS_BACKENDS",
    "ClosedLoopError",
    "LegOutcome",
    "Progress",
    "SimRunResult",
    "SimRunSpec",
    "SurfaceLoop",
    "cycle_targets",
    "run_closed_loop",
    "simulate",
]

FloatArray = npt.NDArray[np.float64]
PoseSource = Callable[[], FloatArray]
Point = tuple[float, float]
CycleKind = Literal["tiles", "material"]


class _FellOff(Exception):
    """Internal: the physics says the object left the surface (ends the leg)."""

    def __init__(self, position: FloatArray) -> None:
        self.position = position
        super().__init__(
            f"the object fell off the surface at ({position[0]:.1f}, {position[1]:.1f}) mm"
        )


class ClosedLoopError(ValueError):
    """A run that cannot be set up: ``field`` names the bad setting, ``expected``
    what would be accepted and ``got`` what arrived."""

    def __init__(self, field: str, expected: str, got: object) -> None:
        self.field, self.expected, self.got = field, expected, got
        super().__init__(f"{field}: expected {expected}, got {got!r}")


# ---------------------------------------------------------------------- coupling


class SurfaceLoop:
    """Drive ``physics`` from ``poses()`` on the loop clock (see the module docstring).

    ``poses()`` returns the plate poses now, (rows, cols, 3) of (δ rad, φ rad,
    r mm) in the array frame — the motors' true state, not a command.
    ``pose_rate_hz``: how often poses are read and set (Hz); ``dt``: the
    physics step (s); ``record_hz``: how often the object's position is
    appended to :attr:`trajectory` (Hz, 0: never).
    """

    def __init__(
        self,
        physics: SurfacePhysics,
        poses: PoseSource,
        *,
        pose_rate_hz: float = 100.0,
        dt: float = 1e-3,
        record_hz: float = 20.0,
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
        st = self.physics.object_state()
        p = st.position
        t = self._steps * self.dt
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


# ---------------------------------------------------------------------- runs


@dataclass(frozen=True)
class SimRunSpec:
    """Everything a closed-loop run is made from.

    ``rows`` × ``cols`` array (geometry ``array``, default the paper's);
    ``object`` placed at ``start`` (x, y mm); ``targets`` (x, y mm) visited in
    order, one leg each; ``seed`` for the bus, the tracker noise and the
    physics; ``physics`` backend (:data:`PHYSICS_BACKENDS`); ``phi_meaning`` of
    the pose table (None: the table's own); ``controller`` base config
    (``phi_meaning`` above overrides its own); ``timeout_s`` for the whole run
    (loop s); ``pose_rate_hz``, ``physics_dt`` (s), ``record_hz`` of the
    coupling; tracker ``noise_mm``, ``latency_s``, ``tracker_hz``;
    ``realtime``: run on the wall clock instead of virtual time; ``task`` a
    label for records; ``object_params`` replaces the object's contact model.
    """

    rows: int = 2
    cols: int = 2
    object: ObjectKind = ObjectKind.PUCK
    start: Point = (-130.5, 130.5)
    targets: tuple[Point, ...] = ((150.5, -110.5),)
    seed: int = 0
    physics: str = "25d"
    phi_meaning: Literal["polar", "plate_tilt"] | None = None
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    array: ArrayGeometry | None = None
    timeout_s: float = 120.0
    pose_rate_hz: float = 100.0
    physics_dt: float = 1e-3
    record_hz: float = 20.0
    noise_mm: float = 0.0
    latency_s: float = 0.0
    tracker_hz: float = 120.0
    realtime: bool = False
    task: str = "point-to-point"
    #: Contact parameters replacing the object's defaults (friction, rolling resistance).
    object_params: ObjectSpec | None = None

    def geometry(self) -> ArrayGeometry:
        geom = self.array or ArrayGeometry()
        if (geom.rows, geom.cols) != (self.rows, self.cols):
            geom = geom.model_copy(update={"rows": self.rows, "cols": self.cols})
        return geom

    def controller_config(self) -> ControllerConfig:
        if self.phi_meaning is None:
            return self.controller
        return self.controller.model_copy(update={"phi_meaning": self.phi_meaning})

    def validate(self) -> RegionPartition:
        """Check the spec; returns the array's partition. Raises :class:`ClosedLoopError`."""
        if self.physics not in PHYSICS_BACKENDS:
            raise ClosedLoopError("physics", f"one of {', '.join(PHYSICS_BACKENDS)}", self.physics)
        if not backend_available(self.physics):
            raise ClosedLoopError(
                "physics",
                f"an installed backend (for {self.physics!r}: pip install 'tilenet[mujoco]')",
                self.physics,
            )
        if not self.targets:
            raise ClosedLoopError("targets", "at least one target (x, y) mm", self.targets)
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ClosedLoopError("timeout_s", "a time > 0 s", self.timeout_s)
        if not (math.isfinite(self.pose_rate_hz) and 0 < self.pose_rate_hz <= 1 / self.physics_dt):
            raise ClosedLoopError(
                "pose_rate_hz",
                f"a rate in (0, {1 / self.physics_dt:g}] Hz (at most one update per physics step)",
                self.pose_rate_hz,
            )
        object_spec(self.object)
        part = RegionPartition(self.geometry())
        x0, x1, y0, y1 = part.outline
        for name, pt in [("start", self.start), *(("target", t) for t in self.targets)]:
            if part.region_at(*pt) is None:
                raise ClosedLoopError(
                    name,
                    f"a point on the array, x in [{x0:.1f}, {x1:.1f}], "
                    f"y in [{y0:.1f}, {y1:.1f}] mm",
                    pt,
                )
        return part

    def to_dict(self) -> dict[str, Any]:
        return {
            "array": f"{self.rows}x{self.cols}",
            "object": self.object.value,
            "task": self.task,
            "start": list(self.start),
            "targets": [list(t) for t in self.targets],
            "seed": self.seed,
            "physics": self.physics,
            "phi_meaning": self.controller_config().load_table().phi_meaning,
            "timeout_s": self.timeout_s,
            "pose_rate_hz": self.pose_rate_hz,
            "physics_dt": self.physics_dt,
            "noise_mm": self.noise_mm,
            "latency_s": self.latency_s,
            "realtime": self.realtime,
            "object_params": None
            if self.object_params is None
            else {
                "mu_static": self.object_params.mu_static,
                "mu_kinetic": self.object_params.mu_kinetic,
                "rolling_resistance": self.object_params.rolling_resistance,
            },
        }


@dataclass(frozen=True)
class LegOutcome:
    """One leg of a run: the ``target`` (x, y mm), whether it was ``reached``, the
    loop seconds it took, the confirmed regions on the way, the final phase and
    the coordinator's reason."""

    target: Point
    reached: bool
    time_s: float
    path: tuple[str, ...]
    phase: str
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "target": list(self.target),
            "reached": self.reached,
            "time_s": self.time_s,
            "path": list(self.path),
            "phase": self.phase,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Progress:
    """What :func:`run_closed_loop` tells its ``on_progress`` hook every tick."""

    time_s: float
    leg: int
    legs: int
    phase: str
    region: str | None
    next_region: str | None
    object_xy: Point | None
    distance_mm: float | None


@dataclass
class SimRunResult:
    """The outcome of a run: its spec, every leg, the object's trajectory
    ((t s, x, y, z mm) rows, t from the start of the run), the pose each tile
    actually took and how often the tiles saturated a pose, and the wall time."""

    spec: SimRunSpec
    legs: list[LegOutcome]
    trajectory: FloatArray
    time_s: float
    wall_s: float
    saturated: int = 0
    poses_taken: int = 0
    material: dict[str, int] = field(default_factory=dict)
    final_position: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    #: Phase changes and region entries, t in s from the start of the run.
    events: list[dict[str, Any]] = field(default_factory=list)
    #: The coordinator's whole JSON-lines record (commands, poses taken, states).
    record: str = field(default="", repr=False)

    @property
    def reached(self) -> bool:
        """Every leg reached its target."""
        return bool(self.legs) and all(leg.reached for leg in self.legs)

    @property
    def path(self) -> list[str]:
        """Every leg's regions in order, with the repeated boundary region dropped."""
        out: list[str] = []
        for leg in self.legs:
            for r in leg.path:
                if not out or out[-1] != r:
                    out.append(r)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "spec": self.spec.to_dict(),
            "reached": self.reached,
            "time_s": self.time_s,
            "wall_s": self.wall_s,
            "legs": [leg.to_dict() for leg in self.legs],
            "path": self.path,
            "poses_taken": self.poses_taken,
            "saturated": self.saturated,
            "material": self.material,
            "final_position": list(self.final_position),
            "events": self.events,
            "trajectory": [[round(float(v), 3) for v in row] for row in self.trajectory],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


def cycle_targets(partition: RegionPartition, kind: CycleKind, cycles: int) -> list[Point]:
    """The waypoints of the paper's cyclic tasks, ``cycles`` times round.

    ``"tiles"``: tile centre to tile centre clockwise (seen from above) round the
    array's outer ring of tiles, starting after tile (0, 0) and ending back on it.
    ``"material"``: the centres of the four strips round centre region (0, 0)
    (north, east, south, west), starting after the north strip and ending on it:
    a tour that never needs a tile region.
    """
    if cycles < 1:
        raise ClosedLoopError("cycles", "at least 1", cycles)
    rows, cols = partition.rows, partition.cols
    if kind == "tiles":
        if rows < 2 and cols < 2:
            raise ClosedLoopError("cycle", "an array with at least two tiles", (rows, cols))
        ring: list[tuple[int, int]] = [(0, c) for c in range(cols)]
        ring += [(r, cols - 1) for r in range(1, rows)]
        if rows > 1:
            ring += [(rows - 1, c) for c in range(cols - 2, -1, -1)]
        if cols > 1:
            ring += [(r, 0) for r in range(rows - 2, 0, -1)]
        lap = [partition.region(RegionId.tile(*rc)).centre for rc in ring]
    elif kind == "material":
        if rows < 2 or cols < 2:
            raise ClosedLoopError("cycle", "at least a 2×2 array for a material tour", (rows, cols))
        strips = [
            RegionId.inter_tile((0, 0), (0, 1)),
            RegionId.inter_tile((0, 1), (1, 1)),
            RegionId.inter_tile((1, 0), (1, 1)),
            RegionId.inter_tile((0, 0), (1, 0)),
        ]
        lap = [partition.region(s).centre for s in strips]
    else:
        raise ClosedLoopError("cycle", "'tiles' or 'material'", kind)
    # Start on lap[0]; visit lap[1:], then lap[0] again, ``cycles`` times.
    return [lap[(k + 1) % len(lap)] for k in range(len(lap) * cycles)]


def _build_physics(spec: SimRunSpec, geom: ArrayGeometry) -> SurfacePhysics:
    """The backend ``spec.physics`` names (:func:`sim.physics.backends.make_physics`)."""
    return make_physics(spec.physics, geom, seed=spec.seed)


async def run_closed_loop(
    spec: SimRunSpec,
    *,
    on_progress: Callable[[Progress], Awaitable[None]] | None = None,
    va_config: VirtualArrayConfig | None = None,
    physics: SurfacePhysics | None = None,
) -> SimRunResult:
    """Run ``spec`` on the running loop (virtual or real time); see the module docstring.

    ``on_progress`` is awaited after every control tick. ``va_config`` replaces the
    virtual array's config (its geometry and seed are taken from ``spec``).
    ``physics`` replaces the backend ``spec.physics`` names (it must be for the
    same array, at neutral poses, with no object yet).
    Raises :class:`ClosedLoopError` for a bad spec and
    :class:`~sim.physics.PlacementError` for a start point with no surface.
    """
    partition = spec.validate()
    geom = spec.geometry()
    cfg = spec.controller_config()
    loop = asyncio.get_running_loop()
    wall0 = time.perf_counter()  # wall time is reported, never used to drive the run
    base = va_config or VirtualArrayConfig()
    va = VirtualArray(spec.rows, spec.cols, replace(base, array=geom, seed=spec.seed))
    if physics is None:
        physics = _build_physics(spec, geom)
    physics.place_object(spec.object, *spec.start, spec=spec.object_params)
    surface = SurfaceLoop(
        physics,
        lambda: va.poses(measured=False),
        pose_rate_hz=spec.pose_rate_hz,
        dt=spec.physics_dt,
        record_hz=spec.record_hz,
    )
    tracker = GroundTruthTracker(
        surface.true_pose,
        noise_mm=spec.noise_mm,
        latency_s=spec.latency_s,
        rate_hz=spec.tracker_hz,
        seed=spec.seed,
    )
    log = io.StringIO()
    legs: list[LegOutcome] = []
    t_start = 0.0
    async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(spec.rows, spec.cols))
        controller = Controller(partition, spec.targets[0], cfg)
        leg_index = 0

        async def tick(res: StepResult) -> None:
            # The controller's regions are static plan-view rectangles, but tilted
            # plates pull the real surface's outline inwards: an object can fall
            # off while its centre is still inside a region, and the controller
            # would push on for ever. The simulator knows; it ends the leg.
            st_obj = physics.object_state()
            if not st_obj.on_array:
                raise _FellOff(st_obj.position)
            if on_progress is None:
                return
            st = res.state
            await on_progress(
                Progress(
                    time_s=st.time - t_start,
                    leg=leg_index,
                    legs=len(spec.targets),
                    phase=st.phase.value,
                    region=None if st.region is None else str(st.region),
                    next_region=None if st.next_region is None else str(st.next_region),
                    object_xy=st.object_xy,
                    distance_mm=st.distance_mm,
                )
            )

        coord = Coordinator(
            client, tracker, controller, geom, recorder=RunRecorder(log), on_tick=tick
        )
        # Set the array up before the object is let go: enumeration and discovery
        # take a second of loop time in which the tiles stay neutral anyway.
        await coord.setup()
        async with asyncio.TaskGroup() as tg:
            surface.start()
            t_start = surface.t0
            feeder = tg.create_task(surface.run(), name="surface physics")
            try:
                async with tracker:
                    for leg_index, target in enumerate(spec.targets):
                        remaining = spec.timeout_s - (loop.time() - t_start)
                        if remaining <= 0:
                            break
                        if leg_index > 0:
                            controller.set_target(target, loop.time())
                        leg_t0 = loop.time()
                        try:
                            out = await coord.run(max_time_s=remaining)
                        except (_FellOff, BaseExceptionGroup) as caught:
                            exc = _only_fell_off(caught)
                            legs.append(
                                LegOutcome(
                                    target=(float(target[0]), float(target[1])),
                                    reached=False,
                                    time_s=loop.time() - leg_t0,
                                    path=_leg_path(coord.path),
                                    phase="FELL_OFF",
                                    reason=str(exc),
                                )
                            )
                            break
                        legs.append(
                            LegOutcome(
                                target=(float(target[0]), float(target[1])),
                                reached=out.reached,
                                time_s=out.time_s,
                                path=_leg_path(out.path),
                                phase=out.phase.value,
                                reason=out.reason,
                            )
                        )
                        coord.path.clear()
                        if not out.reached:
                            break
            finally:
                feeder.cancel()
        end = loop.time()
        surface.advance(end)
    record = log.getvalue()
    saturated, taken, events = _digest(record, t_start)
    final = physics.object_state().position
    return SimRunResult(
        spec=spec,
        legs=legs,
        trajectory=np.asarray(surface.trajectory, dtype=np.float64).reshape(-1, 4),
        time_s=end - t_start,
        wall_s=time.perf_counter() - wall0,
        saturated=saturated,
        poses_taken=taken,
        material=dict(coord.material_counts),
        final_position=(float(final[0]), float(final[1]), float(final[2])),
        events=events,
        record=record,
    )


def _only_fell_off(exc: BaseException) -> _FellOff:
    """The :class:`_FellOff` in ``exc`` (a TaskGroup may wrap it); re-raise anything else."""
    if isinstance(exc, _FellOff):
        return exc
    if isinstance(exc, BaseExceptionGroup):
        match, rest = exc.split(_FellOff)
        if match is not None and rest is None:
            leaf = match.exceptions[0]
            while isinstance(leaf, BaseExceptionGroup):
                leaf = leaf.exceptions[0]
            assert isinstance(leaf, _FellOff)
            return leaf
    raise exc


def _leg_path(path: Sequence[RegionId]) -> tuple[str, ...]:
    out: list[str] = []
    for r in path:
        s = str(r)
        if not out or out[-1] != s:
            out.append(s)
    return tuple(out)


def _digest(jsonl: str, t_start: float) -> tuple[int, int, list[dict[str, Any]]]:
    """From the coordinator's JSON-lines record: (poses saturated, poses taken,
    phase changes and region entries with t relative to the run's start)."""
    saturated = taken = 0
    events: list[dict[str, Any]] = []
    for line in jsonl.splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        kind = rec.get("kind")
        if kind == "pose_taken":
            taken += 1
            saturated += bool(rec.get("saturated"))
        elif kind == "event" and rec.get("event") in ("phase", "region_entered"):
            ev = {k: v for k, v in rec.items() if k != "kind"}
            if "t" in ev:
                ev["t"] = round(float(ev["t"]) - t_start, 4)
            events.append(ev)
    return saturated, taken, events


def simulate(
    spec: SimRunSpec,
    *,
    on_progress: Callable[[Progress], Awaitable[None]] | None = None,
) -> SimRunResult:
    """Run ``spec`` to the end on a fresh loop: virtual time (``looptime``) unless
    ``spec.realtime``."""
    if spec.realtime:
        return asyncio.run(run_closed_loop(spec, on_progress=on_progress))
    return run_virtual(lambda: run_closed_loop(spec, on_progress=on_progress))
