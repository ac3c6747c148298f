"""What the one-object and the several-object run specs check and derive alike.

:class:`sim.closed_loop.SimRunSpec` and :class:`sim.multi_loop.MultiRunSpec`
both name an array by ``rows`` × ``cols`` (with an optional geometry), a
controller configuration with an optional ``phi_meaning`` override, a physics
backend and a run time limit; these functions are the one statement of each.
Both runs are also coupled alike (:class:`RunCoupling`): the virtual array
(:func:`virtual_array`), the physics fed with its motors' true poses
(:func:`surface_loop`) and a ground-truth tracker per object
(:func:`ground_truth_tracker`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Literal, Protocol

from sim.physics import SurfacePhysics
from sim.physics.backends import PHYSICS_BACKENDS, backend_available
from sim.surface_loop import ClosedLoopError, RecordHook, SurfaceLoop
from sim.tracking import GroundTruthTracker, TruePose
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.control import ControllerConfig
from tilenet.geometry import ArrayGeometry

__all__ = [
    "RunCoupling",
    "check_physics",
    "check_timeout",
    "ground_truth_tracker",
    "sized_geometry",
    "surface_loop",
    "virtual_array",
    "with_phi_meaning",
]


class RunCoupling(Protocol):
    """What both run specs say about the array, the physics coupling and the tracker."""

    @property
    def rows(self) -> int: ...
    @property
    def cols(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def pose_rate_hz(self) -> float: ...
    @property
    def physics_dt(self) -> float: ...
    @property
    def record_hz(self) -> float: ...
    @property
    def noise_mm(self) -> float: ...
    @property
    def latency_s(self) -> float: ...
    @property
    def tracker_hz(self) -> float: ...


def sized_geometry(array: ArrayGeometry | None, rows: int, cols: int) -> ArrayGeometry:
    """``array`` (default: the paper's geometry) with ``rows`` × ``cols`` tiles."""
    geom = array or ArrayGeometry()
    if (geom.rows, geom.cols) != (rows, cols):
        geom = geom.model_copy(update={"rows": rows, "cols": cols})
    return geom


def with_phi_meaning(
    controller: ControllerConfig, phi_meaning: Literal["polar", "plate_tilt"] | None
) -> ControllerConfig:
    """``controller`` with its ``phi_meaning`` replaced, unless ``phi_meaning`` is None."""
    if phi_meaning is None:
        return controller
    return controller.model_copy(update={"phi_meaning": phi_meaning})


def check_physics(physics: str) -> None:
    """:class:`ClosedLoopError` unless ``physics`` names an installed backend."""
    if physics not in PHYSICS_BACKENDS:
        raise ClosedLoopError("physics", f"one of {', '.join(PHYSICS_BACKENDS)}", physics)
    if not backend_available(physics):
        raise ClosedLoopError(
            "physics",
            f"an installed backend (for {physics!r}: pip install 'tilenet[{physics}]')",
            physics,
        )


def check_timeout(timeout_s: float) -> None:
    """:class:`ClosedLoopError` unless ``timeout_s`` is a finite time > 0 s."""
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ClosedLoopError("timeout_s", "a time > 0 s", timeout_s)


def virtual_array(
    spec: RunCoupling, geometry: ArrayGeometry, base: VirtualArrayConfig | None
) -> VirtualArray:
    """The spec's virtual array: ``base`` (default settings) on ``geometry``, seeded."""
    config = replace(base or VirtualArrayConfig(), array=geometry, seed=spec.seed)
    return VirtualArray(spec.rows, spec.cols, config)


def surface_loop(
    spec: RunCoupling,
    physics: SurfacePhysics,
    va: VirtualArray,
    *,
    on_record: RecordHook | None = None,
) -> SurfaceLoop:
    """``physics`` fed with ``va``'s motors' true poses at the spec's pose rate,
    stepped every ``physics_dt`` s, recorded at ``record_hz`` (``on_record``: see
    :class:`~sim.surface_loop.SurfaceLoop`)."""
    return SurfaceLoop(
        physics,
        lambda: va.poses(measured=False),
        pose_rate_hz=spec.pose_rate_hz,
        dt=spec.physics_dt,
        record_hz=spec.record_hz,
        on_record=on_record,
    )


def ground_truth_tracker(
    spec: RunCoupling, pose: Callable[[], TruePose], *, seed: int, object_id: int = 0
) -> GroundTruthTracker:
    """A tracker of ``pose`` with the spec's noise (mm), latency (s) and rate (Hz)."""
    return GroundTruthTracker(
        pose,
        noise_mm=spec.noise_mm,
        latency_s=spec.latency_s,
        rate_hz=spec.tracker_hz,
        seed=seed,
        object_id=object_id,
    )
