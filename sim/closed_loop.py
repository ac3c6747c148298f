"""The closed-loop simulation: coordinator, tile agents, simulated bus and surface physics.

Theory of operation
-------------------
Two layers: :class:`~sim.surface_loop.SurfaceLoop` couples any source of plate poses to
a :class:`~sim.physics.SurfacePhysics` on the event loop's clock;
:func:`run_closed_loop` builds a whole run — a :class:`~sim.virtual_array.VirtualArray`
(real tile agents on the simulated bus, motors in one bank), a
:class:`~tilenet.coordinator.Coordinator` on a
:class:`~firmware_proto.session.HostSession` over the array's USB link (it talks to the
tiles only through the wire protocol), a :class:`SurfaceLoop` fed with the motors'
*true* joint angles through forward kinematics (:meth:`VirtualArray.poses`, array frame)
and a :class:`~sim.tracking.GroundTruthTracker` on the physics object — all under one
``TaskGroup``. A run is a list of *legs* (one target each); a cyclic task is several
legs. Between legs the coordinator leaves the tiles in safe hold and the controller is
given the next target. The run's figures (poses taken, saturations, phase changes and
region entries) are read from the coordinator's events
(:mod:`tilenet.coordinator.events`) as they happen.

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
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from firmware_proto.session import HostSession
from sim.physics import ObjectKind, ObjectSpec, SurfacePhysics, object_spec
from sim.physics.backends import PHYSICS_BACKENDS, make_physics
from sim.run_spec import (
    check_physics,
    check_timeout,
    ground_truth_tracker,
    sized_geometry,
    surface_loop,
    virtual_array,
    with_phi_meaning,
)
from sim.run_watch import RunParts, RunWatcher, WatchedObject
from sim.surface_loop import ClosedLoopError, SurfaceLoop
from sim.virtual_array import VirtualArrayConfig
from sim.virtual_time import run_virtual
from tilenet.control import (
    ControllerConfig,
    ControllerContext,
    StepResult,
    controller_name_for,
    make_controller,
)
from tilenet.coordinator import Coordinator, Event, EventKind, EventSink, RunRecorder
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
#: (x, y) mm, array frame.
Point = tuple[float, float]
CycleKind = Literal["tiles", "material"]


class _FellOff(Exception):
    """Internal: the physics says the object left the surface (ends the leg)."""

    def __init__(self, position: FloatArray) -> None:
        self.position = position
        super().__init__(
            f"the object fell off the surface at ({position[0]:.1f}, {position[1]:.1f}) mm"
        )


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
    label for records; ``object_params`` replaces the object's contact model;
    ``controller_name`` the controller (:mod:`tilenet.control.registry`; None:
    the paper's state machine).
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
    #: The controller by name (entry point group ``tilenet.controllers``; None: by
    #: the object's class, :func:`tilenet.control.controller_name_for`).
    controller_name: str | None = None
    #: Keyword options of the physics backend's constructor (e.g. the sheet's
    #: ``material``, :class:`sim.physics.sheet_params.SheetMaterial`).
    physics_options: Mapping[str, Any] = field(default_factory=dict)

    def geometry(self) -> ArrayGeometry:
        return sized_geometry(self.array, self.rows, self.cols)

    def controller_config(self) -> ControllerConfig:
        return with_phi_meaning(self.controller, self.phi_meaning)

    def validate(self) -> RegionPartition:
        """Check the spec; returns the array's partition. Raises :class:`ClosedLoopError`."""
        check_physics(self.physics)
        if not self.targets:
            raise ClosedLoopError("targets", "at least one target (x, y) mm", self.targets)
        check_timeout(self.timeout_s)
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
            **({} if self.controller_name is None else {"controller": self.controller_name}),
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


async def run_closed_loop(
    spec: SimRunSpec,
    *,
    on_progress: Callable[[Progress], Awaitable[None]] | None = None,
    va_config: VirtualArrayConfig | None = None,
    physics: SurfacePhysics | None = None,
    watcher: RunWatcher | None = None,
) -> SimRunResult:
    """Run ``spec`` on the running loop (virtual or real time); see the module docstring.

    ``on_progress`` is awaited after every control tick. ``va_config`` replaces the
    virtual array's config (its geometry and seed are taken from ``spec``).
    ``physics`` replaces the backend ``spec.physics`` names (it must be for the
    same array, at neutral poses, with no object yet). ``watcher`` is attached
    to the run's parts before setup (:mod:`sim.run_watch`).
    Raises :class:`ClosedLoopError` for a bad spec and
    :class:`~sim.physics.PlacementError` for a start point with no surface.
    """
    partition = spec.validate()
    geom = spec.geometry()
    loop = asyncio.get_running_loop()
    wall0 = time.perf_counter()  # wall time is reported, never used to drive the run
    va = virtual_array(spec, geom, va_config)
    if physics is None:
        physics = make_physics(spec.physics, geom, seed=spec.seed, **spec.physics_options)
    physics.place_object(spec.object, *spec.start, spec=spec.object_params)
    surface = surface_loop(spec, physics, va)
    tracker = ground_truth_tracker(spec, surface.true_pose, seed=spec.seed)
    log = io.StringIO()
    recorder = RunRecorder(log)
    legs = _Legs(spec, physics, on_progress)
    tally = _Tally()
    async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(spec.rows, spec.cols))
        context = ControllerContext(
            geom,
            partition,
            spec.object.value,
            0,
            (float(spec.targets[0][0]), float(spec.targets[0][1])),
            spec.controller_config(),
        )
        controller = make_controller(
            context, controller_name_for(spec.object.value, spec.controller_name)
        )
        events = EventSink()
        coord = Coordinator(
            client,
            tracker,
            controller,
            geom,
            recorder=recorder,
            events=events,
            on_tick=legs.tick,
        )
        events.subscribe(tally)
        if watcher is not None:
            obj = WatchedObject("0", tracker.object_id, spec.object.value, spec.start, spec.targets)
            watcher.attach(
                RunParts.of_run(va, physics, surface, [tracker], recorder, {"0": coord}, [obj])
            )
        # Set the array up before the object is let go: enumeration and discovery
        # take a second of loop time in which the tiles stay neutral anyway.
        await coord.setup()
        async with surface.feeding() as t0, tracker:
            legs.t_start = t0
            await legs.run(coord)
        end = loop.time()
        surface.advance(end)
    final = physics.object_state().position
    return SimRunResult(
        spec=spec,
        legs=legs.outcomes,
        trajectory=np.asarray(surface.trajectory, dtype=np.float64).reshape(-1, 4),
        time_s=end - legs.t_start,
        wall_s=time.perf_counter() - wall0,
        saturated=tally.saturated,
        poses_taken=tally.taken,
        material=dict(coord.material_counts),
        final_position=(float(final[0]), float(final[1]), float(final[2])),
        events=tally.relative_events(legs.t_start),
        record=log.getvalue(),
    )


class _Legs:
    """The legs of one run: the coordinator run once per target, in order."""

    def __init__(
        self,
        spec: SimRunSpec,
        physics: SurfacePhysics,
        on_progress: Callable[[Progress], Awaitable[None]] | None,
    ) -> None:
        self.spec = spec
        self.physics = physics
        self.on_progress = on_progress
        self.index = 0
        #: Loop time (s) the run started at (physics time 0).
        self.t_start = 0.0
        self.outcomes: list[LegOutcome] = []

    async def tick(self, res: StepResult) -> None:
        """The coordinator's ``on_tick``: end the leg if the object fell off; report progress."""
        # The controller's regions are static plan-view rectangles, but tilted
        # plates pull the real surface's outline inwards: an object can fall
        # off while its centre is still inside a region, and the controller
        # would push on for ever. The simulator knows; it ends the leg.
        st_obj = self.physics.object_state()
        if not st_obj.on_array:
            raise _FellOff(st_obj.position)
        if self.on_progress is None:
            return
        st = res.state
        await self.on_progress(
            Progress(
                time_s=st.time - self.t_start,
                leg=self.index,
                legs=len(self.spec.targets),
                phase=st.phase.value,
                region=None if st.region is None else str(st.region),
                next_region=None if st.next_region is None else str(st.next_region),
                object_xy=st.object_xy,
                distance_mm=st.distance_mm,
            )
        )

    async def run(self, coord: Coordinator) -> None:
        """Every leg until one fails or the run's time is up."""
        loop = asyncio.get_running_loop()
        for index, target in enumerate(self.spec.targets):
            self.index = index
            remaining = self.spec.timeout_s - (loop.time() - self.t_start)
            if remaining <= 0:
                break
            if index > 0:
                coord.controller.set_target(target, loop.time())
            leg = await self._leg(coord, (float(target[0]), float(target[1])), remaining)
            self.outcomes.append(leg)
            if not leg.reached:
                break
            coord.path.clear()

    async def _leg(self, coord: Coordinator, target: Point, remaining: float) -> LegOutcome:
        loop = asyncio.get_running_loop()
        leg_t0 = loop.time()
        try:
            out = await coord.run(max_time_s=remaining)
        except (_FellOff, BaseExceptionGroup) as caught:
            exc = _only_fell_off(caught)
            return LegOutcome(
                target=target,
                reached=False,
                time_s=loop.time() - leg_t0,
                path=_leg_path(coord.path),
                phase="FELL_OFF",
                reason=str(exc),
            )
        return LegOutcome(
            target=target,
            reached=out.reached,
            time_s=out.time_s,
            path=_leg_path(out.path),
            phase=out.phase.value,
            reason=out.reason,
        )


class _Tally:
    """An event subscriber: poses taken and saturated, phase changes and region entries."""

    def __init__(self) -> None:
        self.taken = 0
        self.saturated = 0
        self._events: list[tuple[float, dict[str, Any]]] = []

    def __call__(self, event: Event) -> None:
        if event.kind is EventKind.POSE_TAKEN:
            self.taken += 1
            self.saturated += bool(event.fields["saturated"])
        elif event.kind in (EventKind.PHASE, EventKind.REGION_ENTERED):
            _, fields = event.record()
            self._events.append((event.t, fields))

    def relative_events(self, t_start: float) -> list[dict[str, Any]]:
        """The phase changes and region entries, ``t`` in s from ``t_start`` (JSON-safe)."""
        return [
            json.loads(json.dumps({"t": round(t - t_start, 4), **fields}))
            for t, fields in self._events
        ]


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


def simulate(
    spec: SimRunSpec,
    *,
    on_progress: Callable[[Progress], Awaitable[None]] | None = None,
    watcher: RunWatcher | None = None,
) -> SimRunResult:
    """Run ``spec`` to the end on a fresh loop: virtual time
    (:func:`~sim.virtual_time.run_virtual`, one no-op cycle per clock jump: the
    closed loop has no real I/O) unless ``spec.realtime``. ``watcher``: see
    :func:`run_closed_loop`."""
    if spec.realtime:
        return asyncio.run(run_closed_loop(spec, on_progress=on_progress, watcher=watcher))
    return run_virtual(lambda: run_closed_loop(spec, on_progress=on_progress, watcher=watcher))
