"""The surface-physics interface every backend implements, its state and errors.

Error tree::

    PhysicsError (ValueError)
    ├── PoseArrayError     poses of the wrong shape or not finite
    ├── PlacementError     an object placed where there is no surface
    ├── NoObjectError      object state asked for before any object is placed
    └── StepError          a non-positive or non-finite time step

Frames and units: array frame (x east, y north, z up, origin at the array
centre's base plane), mm, mm/s, s; poses (δ, φ, r) in rad, rad, mm with δ
measured in the array frame.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.physics.objects import ObjectKind, ObjectSpec
from tilenet.geometry import ArrayGeometry

__all__ = [
    "NoObjectError",
    "ObjectState",
    "PhysicsError",
    "PlacementError",
    "PoseArrayError",
    "StepError",
    "SurfacePhysics",
    "placement_point",
]

FloatArray = npt.NDArray[np.float64]


class PhysicsError(ValueError):
    """Base of every error the physics backends raise for bad input."""


class PoseArrayError(PhysicsError):
    """Plate poses were not a finite (rows, cols, 3) array."""

    def __init__(self, expected: tuple[int, ...], got: tuple[int, ...], reason: str = "") -> None:
        self.expected, self.got = expected, got
        why = f" ({reason})" if reason else ""
        super().__init__(f"plate poses must be a finite array of shape {expected}, got {got}{why}")


class PlacementError(PhysicsError):
    """An object was placed at a plan-view point with no surface under it."""

    def __init__(self, x: float, y: float, reason: str) -> None:
        self.x, self.y, self.reason = x, y, reason
        super().__init__(f"cannot place an object at ({x:.1f}, {y:.1f}) mm: {reason}")


class NoObjectError(PhysicsError):
    """The object's state was asked for before :meth:`SurfacePhysics.place_object`."""

    def __init__(self) -> None:
        super().__init__("no object on the surface: call place_object(kind, x, y) first")


class StepError(PhysicsError):
    """A time step was not a positive finite number of seconds."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        super().__init__(f"time step must be a positive finite number of seconds, got {dt!r}")


@dataclass(frozen=True)
class ObjectState:
    """Snapshot of the object.

    ``position`` is the centroid (3,) and ``velocity`` its absolute velocity
    (3,) in the array frame (mm, mm/s) at simulated ``time`` (s).
    ``in_contact``: resting on or sliding/rolling over the surface (False while
    airborne). ``on_array``: still over the array outline (False once it has
    left it; it then falls to the floor and stays there). ``sticking``: held by
    static friction (carried with the surface).
    """

    kind: ObjectKind
    time: float
    position: FloatArray
    velocity: FloatArray
    in_contact: bool
    on_array: bool
    sticking: bool


class SurfacePhysics(ABC):
    """One manipulated object on the surface of an array.

    Drive it by alternating :meth:`set_plate_poses` (the tiles' ACTUAL poses,
    from simulated motors via forward kinematics) and :meth:`step`. Runs are
    deterministic for a given seed.
    """

    #: The array this surface belongs to.
    array: ArrayGeometry

    @property
    @abstractmethod
    def time(self) -> float:
        """Simulated time, s."""

    @abstractmethod
    def set_plate_poses(self, poses: npt.ArrayLike) -> None:
        """Set every tile's plate pose: (rows, cols, 3) of (δ, φ, r), array frame."""

    @abstractmethod
    def step(self, dt: float) -> None:
        """Advance the simulation by ``dt`` seconds (poses held)."""

    @abstractmethod
    def place_object(
        self, kind: ObjectKind | str, x: float, y: float, *, spec: ObjectSpec | None = None
    ) -> ObjectState:
        """Put the object (replacing any) at rest on the surface over (x, y) mm."""

    @abstractmethod
    def object_state(self) -> ObjectState:
        """The object's current state; :class:`NoObjectError` before placement."""

    @abstractmethod
    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Surface height z (mm) under plan-view points; NaN off the array."""

    def _check_poses(self, poses: npt.ArrayLike) -> FloatArray:
        """``poses`` as a finite (rows, cols, 3) float array; :class:`PoseArrayError` if not."""
        expected = (self.array.rows, self.array.cols, 3)
        arr = np.array(poses, dtype=np.float64)
        if arr.shape != expected:
            raise PoseArrayError(expected, arr.shape)
        if not np.all(np.isfinite(arr)):
            raise PoseArrayError(expected, arr.shape, "contains NaN or infinity")
        return arr

    def run(self, duration: float, dt: float = 1e-3) -> ObjectState:
        """Step for ``duration`` seconds in steps of ``dt`` (poses held)."""
        if not (np.isfinite(dt) and dt > 0):
            raise StepError(dt)
        for _ in range(round(duration / dt)):
            self.step(dt)
        return self.object_state()


def placement_point(
    x: float, y: float, *, rng: np.random.Generator, jitter: float
) -> tuple[float, float]:
    """Where an object asked for at (x, y) mm lands: plus N(0, ``jitter``) mm per axis.

    Draws from ``rng`` only when ``jitter`` > 0, so runs without jitter leave the
    generator untouched. Raises :class:`PlacementError` for a non-finite point.
    """
    if jitter > 0:
        x += float(rng.normal(0.0, jitter))
        y += float(rng.normal(0.0, jitter))
    x, y = float(x), float(y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlacementError(x, y, "coordinates must be finite")
    return x, y
