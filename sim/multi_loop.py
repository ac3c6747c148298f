"""Several objects in the closed loop: the fleet coordinator, tile agents, bus and physics.

Theory of operation. :func:`run_multi` builds what :func:`sim.closed_loop.run_closed_loop`
builds — a :class:`~sim.virtual_array.VirtualArray`, a
:class:`~firmware_proto.session.HostSession` on its USB link, the surface
physics fed with the motors' true poses (:class:`~sim.surface_loop.SurfaceLoop`)
— with a :class:`~tilenet.coordinator.fleet.FleetCoordinator` in place of the
one-object coordinator, one controller
(:func:`~tilenet.control.registry.make_controller`, by object kind) and one
:class:`~sim.tracking.GroundTruthTracker` per object. Physics object ids are
the task's ids (the trackers' rigid-body ids).

The simulator's side of the task, in the coordinator's ``on_tick`` hook:

* an object whose physics says it left the surface is taken off (``fell off``)
  and retired from the coordinator, as a one-object leg ends FELL_OFF;
* with ``on_arrival = "remove"`` (sorting), an object that reached its target
  is taken off the array (it goes into its bin) and retired (``delivered``);
* objects with an ``arrive_s`` are fed: put at their start (the feed point)
  when their time has come *and* the feed is clear — no object holds the
  feed region's tiles and none is within ``feed_clearance_mm`` of it — or, with
  :attr:`MultiRunSpec.one_at_a_time`, only when no other object is on the
  array (the baseline of delivering them one by one).

The record (:attr:`MultiRunResult.record`, JSON lines) holds the
coordinator's events (each object's on a sink bound to it: ``"object": id``)
and two streams from the simulator: ``object_positions`` (every object's true
position, ``record_hz``) and ``object_contact`` (each object–object contact
the physics counts). :mod:`sim.multi_checks` reads the checks back from it:
tiles serving two objects at once, contacts, minimum separation.

Determinism: in virtual time every clock is the loop's and every random draw
is seeded from :attr:`MultiRunSpec.seed` (tracker noise per object from
``seed`` and the object's id).

Frames and units: array frame, mm, s.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from firmware_proto.session import HostSession
from sim.multi_checks import RunChecks, check_record
from sim.physics import ObjectKind, ObjectState, SurfacePhysics, object_spec
from sim.physics.backends import make_physics
from sim.run_spec import (
    check_physics,
    check_timeout,
    ground_truth_tracker,
    sized_geometry,
    surface_loop,
    virtual_array,
    with_phi_meaning,
)
from sim.surface_loop import ClosedLoopError, SurfaceLoop
from sim.virtual_array import VirtualArrayConfig, run_virtual
from tilenet.control import (
    ControllerConfig,
    ControllerContext,
    controller_name_for,
    make_controller,
)
from tilenet.cooperative import footprint
from tilenet.coordinator import EventSink, RunRecorder
from tilenet.coordinator.fleet import FleetCoordinator, FleetOutcome, FleetStep
from tilenet.geometry import ArrayGeometry, ConfigError
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.regions import RegionPartition
from tilenet.tasks import FleetTask, ObjectTask

__all__ = ["MultiRunResult", "MultiRunSpec", "run_multi", "simulate_multi"]


@dataclass(frozen=True)
class MultiRunSpec:
    """Everything a several-object run is made from.

    ``task`` the objects (kinds, ids, starts, targets, arrivals), how they share
    the array (``mode``) and what happens on arrival; ``rows`` × ``cols`` array
    (geometry ``array``, default the paper's); ``seed``; ``physics`` backend;
    ``controller`` config for every object (``phi_meaning`` overrides its
    own); ``timeout_s`` for the run (loop s); the coupling and tracker
    settings as in :class:`sim.closed_loop.SimRunSpec`; ``one_at_a_time``:
    feed an arriving object only when the array is empty; ``feed_clearance_mm``:
    how far every other object must be from the feed point; ``label`` for
    records.
    """

    task: FleetTask
    rows: int = 4
    cols: int = 4
    seed: int = 0
    physics: str = "25d"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    phi_meaning: Literal["polar", "plate_tilt"] | None = None
    array: ArrayGeometry | None = None
    timeout_s: float = 300.0
    pose_rate_hz: float = 100.0
    physics_dt: float = 1e-3
    record_hz: float = 20.0
    noise_mm: float = 0.0
    latency_s: float = 0.0
    tracker_hz: float = 120.0
    one_at_a_time: bool = False
    feed_clearance_mm: float = 150.0
    label: str = "several objects"

    def geometry(self) -> ArrayGeometry:
        return sized_geometry(self.array, self.rows, self.cols)

    def controller_config(self) -> ControllerConfig:
        return with_phi_meaning(self.controller, self.phi_meaning)

    def validate(self) -> RegionPartition:
        """Check the spec; returns the array's partition. Raises :class:`ClosedLoopError`."""
        check_physics(self.physics)
        check_timeout(self.timeout_s)
        kinds = {k.value for k in ObjectKind}
        for o in self.task.objects:
            if o.kind not in kinds:
                raise ClosedLoopError(
                    f"object {o.id} kind", f"one of {', '.join(sorted(kinds))}", o.kind
                )
        part = RegionPartition(self.geometry())
        try:
            self.task.check(part)
        except ConfigError as exc:
            raise ClosedLoopError(
                "task", "objects that fit the array", "; ".join(exc.problems)
            ) from None
        return part

    def to_dict(self) -> dict[str, Any]:
        return {
            "array": f"{self.rows}x{self.cols}",
            "label": self.label,
            "task": self.task.model_dump(mode="json"),
            "seed": self.seed,
            "physics": self.physics,
            "phi_meaning": self.controller_config().load_table().phi_meaning,
            "timeout_s": self.timeout_s,
            "noise_mm": self.noise_mm,
            "latency_s": self.latency_s,
            "one_at_a_time": self.one_at_a_time,
        }


@dataclass
class MultiRunResult:
    """A several-object run: its spec, the coordinator's outcome, the checks read
    from the record, the simulated and wall times, and the record itself."""

    spec: MultiRunSpec
    outcome: FleetOutcome
    checks: RunChecks
    time_s: float
    wall_s: float
    record: str = field(default="", repr=False)

    @property
    def reached(self) -> int:
        return self.outcome.reached

    def to_dict(self) -> dict[str, Any]:
        return {
            "spec": self.spec.to_dict(),
            "outcome": self.outcome.to_dict(),
            "objects": [o.to_dict() for o in self.outcome.objects],
            "checks": self.checks.to_dict(),
            "time_s": self.time_s,
            "wall_s": self.wall_s,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


class _Sim:
    """The simulator's side of a several-object run (see the module docstring)."""

    def __init__(
        self,
        spec: MultiRunSpec,
        physics: SurfacePhysics,
        recorder: RunRecorder,
        partition: RegionPartition,
        geometry: ArrayGeometry,
    ) -> None:
        self.spec = spec
        self.physics = physics
        self.recorder = recorder
        self.partition = partition
        self.geometry = geometry
        self.fleet: FleetCoordinator | None = None
        self.surface: SurfaceLoop | None = None
        self.stack = contextlib.AsyncExitStack()
        self.pending = sorted(
            (o for o in spec.task.objects if o.arrive_s is not None),
            key=lambda o: (o.arrive_s or 0.0, o.id),
        )
        self._contacts_written = 0
        self.t0 = 0.0

    # -- objects --------------------------------------------------------------

    def place(self, task: ObjectTask) -> None:
        assert task.start is not None
        self.physics.place_object(task.kind, *task.start, object_id=task.id)

    async def add(self, task: ObjectTask, now: float) -> None:
        """Give ``task``'s object a tracker and a controller, and hand it to the fleet."""
        assert self.fleet is not None
        assert self.surface is not None
        surface = self.surface
        oid = task.id
        tracker = ground_truth_tracker(
            self.spec,
            lambda: surface.true_pose_of(oid),
            seed=self.spec.seed * 1000 + oid,
            object_id=oid,
        )
        await self.stack.enter_async_context(tracker)
        context = ControllerContext(
            self.geometry,
            self.partition,
            task.kind,
            oid,
            task.target,
            self.spec.controller_config(),
        )
        name = controller_name_for(task.kind, task.controller, self.spec.task.controllers)
        self.fleet.add_object(task, make_controller(context, name), tracker, now)

    # -- the hook ---------------------------------------------------------------

    async def tick(self, step: FleetStep) -> None:
        """The coordinator's ``on_tick``: falls, deliveries and arrivals."""
        fleet = self.fleet
        assert fleet is not None
        now = asyncio.get_running_loop().time()
        present = set(self.physics.object_ids())
        for oid, res in step.results.items():
            if oid not in present:
                continue
            st = self.physics.object_state(oid)
            if not st.on_array:
                self.physics.remove_object(oid)
                fleet.retire(oid, "fell off", now)
            elif self.spec.task.on_arrival == "remove" and res.state.phase.value == "REACHED":
                self.physics.remove_object(oid)
                fleet.retire(oid, "delivered", now)
        await self.feed(now)
        fleet.expect_more = bool(self.pending)

    async def feed(self, now: float) -> None:
        if not self.pending:
            return
        task = self.pending[0]
        assert task.arrive_s is not None
        assert task.start is not None
        if now - self.t0 < task.arrive_s or not self.feed_clear(task):
            return
        self.pending.pop(0)
        self.place(task)
        await self.add(task, now)

    def feed_clear(self, task: ObjectTask) -> bool:
        assert task.start is not None
        assert self.fleet is not None
        present = self.physics.objects()
        if self.spec.one_at_a_time:
            return not present
        region = self.partition.region_at(*task.start)
        assert region is not None
        if any(self.fleet.reservations.owner(t) is not None for t in footprint(region)):
            return False
        x, y = task.start
        clearance = self.spec.feed_clearance_mm
        return all(
            math.hypot(st.position[0] - x, st.position[1] - y) >= clearance
            for st in present.values()
        )

    # -- the record -------------------------------------------------------------

    def on_record(self, t: float, states: Mapping[int, ObjectState]) -> None:
        """SurfaceLoop's hook: positions, and contacts counted since the last call."""
        loop_t = self.t0 + t
        self.recorder.write(
            "object_positions",
            loop_t,
            positions={
                str(i): [round(float(v), 3) for v in st.position] for i, st in states.items()
            },
        )
        events = self.physics.contacts.events
        for c in events[self._contacts_written :]:
            self.recorder.write(
                "object_contact",
                self.t0 + c.time,
                a=c.a,
                b=c.b,
                position=[float(v) for v in c.position],
                closing_speed=c.closing_speed,
            )
        self._contacts_written = len(events)


async def run_multi(
    spec: MultiRunSpec,
    *,
    va_config: VirtualArrayConfig | None = None,
    physics: SurfacePhysics | None = None,
) -> MultiRunResult:
    """Run ``spec`` on the running loop; see the module docstring.

    Raises :class:`ClosedLoopError` for a bad spec and
    :class:`~sim.physics.PlacementError` for a start with no surface.
    """
    partition = spec.validate()
    geom = spec.geometry()
    loop = asyncio.get_running_loop()
    wall0 = time.perf_counter()  # reported, never used to drive the run
    va = virtual_array(spec, geom, va_config)
    if physics is None:
        physics = make_physics(spec.physics, geom, seed=spec.seed)
    log = io.StringIO()
    recorder = RunRecorder(log, header={"rows": spec.rows, "cols": spec.cols, "label": spec.label})
    sim = _Sim(spec, physics, recorder, partition, geom)
    for task in spec.task.objects:
        if task.arrive_s is None:
            sim.place(task)
    surface = surface_loop(spec, physics, va, on_record=sim.on_record)
    sim.surface = surface
    async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(spec.rows, spec.cols))
        fleet = FleetCoordinator(
            client,
            geom,
            spec.controller_config(),
            mode=spec.task.mode,
            on_arrival=spec.task.on_arrival,
            recorder=recorder,
            events=EventSink(),
            on_tick=sim.tick,
        )
        sim.fleet = fleet
        await fleet.setup()
        async with sim.stack, surface.feeding() as t0:
            sim.t0 = t0
            for task in spec.task.objects:
                if task.arrive_s is None:
                    await sim.add(task, loop.time())
            fleet.expect_more = bool(sim.pending)
            outcome = await fleet.run(max_time_s=spec.timeout_s)
        end = loop.time()
        surface.advance(end)
    recorder.close()
    record = log.getvalue()
    radii = {o.id: object_spec(o.kind).contact_radius for o in spec.task.objects}
    checks = check_record([json.loads(line) for line in record.splitlines()], radii)
    return MultiRunResult(
        spec=spec,
        outcome=outcome,
        checks=checks,
        time_s=end - sim.t0,
        wall_s=time.perf_counter() - wall0,
        record=record,
    )


def simulate_multi(spec: MultiRunSpec) -> MultiRunResult:
    """Run ``spec`` to the end on a fresh loop in virtual time."""
    return run_virtual(lambda: run_multi(spec))
