"""The surface-physics interface every backend implements, its state and errors.

Error tree::

    PhysicsError (ValueError)
    ├── PoseArrayError     poses of the wrong shape or not finite
    ├── PlacementError     an object placed where there is no surface
    ├── NoObjectError      state asked for an object id that is not on the surface
    └── StepError          a non-positive or non-finite time step

Frames and units: array frame (x east, y north, z up, origin at the array
centre's base plane), mm, mm/s, s; poses (δ, φ, r) in rad, rad, mm with δ
measured in the array frame.

Several objects: every object on a surface has an integer id (a tracker's
rigid-body id fits). Each call that addresses an object takes
``object_id``, default :data:`DEFAULT_OBJECT` — so code written for one
object (``place_object(kind, x, y)`` then ``object_state()``) keeps
addressing that one object. Placing with an id already in use replaces that
object; :meth:`SurfacePhysics.objects` gives every object's state, ordered by
id; :attr:`SurfacePhysics.contacts` counts object–object contacts.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.physics.contacts import ContactCounter
from sim.physics.meshes import SheetMesh
from sim.physics.objects import ObjectKind, ObjectSpec
from tilenet.geometry import ArrayGeometry

__all__ = [
    "DEFAULT_OBJECT",
    "NoObjectError",
    "ObjectId",
    "ObjectState",
    "PhysicsError",
    "PlacementError",
    "PoseArrayError",
    "StepError",
    "SurfacePhysics",
    "initial_motion",
    "placement_point",
]

FloatArray = npt.NDArray[np.float64]
#: An object's id on a surface (e.g. its tracker rigid-body id).
ObjectId = int
#: The id the single-object calls (no ``object_id``) address.
DEFAULT_OBJECT: ObjectId = 0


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
    """An object id that is not on the surface (never placed, or removed)."""

    def __init__(self, object_id: ObjectId = DEFAULT_OBJECT, present: tuple[int, ...] = ()) -> None:
        self.object_id, self.present = object_id, present
        if not present:
            msg = "no object on the surface: call place_object(kind, x, y) first"
        else:
            ids = ", ".join(str(i) for i in present)
            msg = f"no object with id {object_id} on the surface (ids present: {ids})"
        super().__init__(msg)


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
    static friction (carried with the surface). ``object_id``: its id.
    """

    kind: ObjectKind
    time: float
    position: FloatArray
    velocity: FloatArray
    in_contact: bool
    on_array: bool
    sticking: bool
    object_id: ObjectId = DEFAULT_OBJECT


class SurfacePhysics(ABC):
    """The manipulated objects on the surface of an array.

    Drive it by alternating :meth:`set_plate_poses` (the tiles' ACTUAL poses,
    from simulated motors via forward kinematics) and :meth:`step`. Runs are
    deterministic for a given seed.
    """

    #: The array this surface belongs to.
    array: ArrayGeometry
    #: Object–object contacts so far (onsets), and the pairs touching now.
    contacts: ContactCounter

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
        self,
        kind: ObjectKind | str,
        x: float,
        y: float,
        *,
        spec: ObjectSpec | None = None,
        object_id: ObjectId = DEFAULT_OBJECT,
        height: float = 0.0,
        velocity: npt.ArrayLike | None = None,
    ) -> ObjectState:
        """Put object ``object_id`` (replacing any with that id) on the surface over
        (x, y) mm: at rest on it, or ``height`` mm above that, moving at ``velocity``
        (3,) mm/s absolute (default still). :class:`PlacementError` where there
        is no surface, or for a negative height or non-finite velocity."""

    @abstractmethod
    def object_state(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        """Object ``object_id``'s current state; :class:`NoObjectError` if it is not here."""

    @abstractmethod
    def remove_object(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        """Take object ``object_id`` off the surface; returns its last state."""

    @abstractmethod
    def object_ids(self) -> tuple[ObjectId, ...]:
        """Ids of the objects on the surface, ascending."""

    def objects(self) -> dict[ObjectId, ObjectState]:
        """Every object's current state, by id (ascending)."""
        return {i: self.object_state(i) for i in self.object_ids()}

    @abstractmethod
    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Surface height z (mm) under plan-view points; NaN off the array."""

    @abstractmethod
    def sheet_mesh(self) -> SheetMesh:
        """The plates and the material as triangles at the current time (see
        :class:`~sim.physics.meshes.SheetMesh`): what a viewer draws."""

    def _check_poses(self, poses: npt.ArrayLike) -> FloatArray:
        """``poses`` as a finite (rows, cols, 3) float array; :class:`PoseArrayError` if not."""
        expected = (self.array.rows, self.array.cols, 3)
        arr = np.array(poses, dtype=np.float64)
        if arr.shape != expected:
            raise PoseArrayError(expected, arr.shape)
        if not np.all(np.isfinite(arr)):
            raise PoseArrayError(expected, arr.shape, "contains NaN or infinity")
        return arr

    def run(
        self, duration: float, dt: float = 1e-3, object_id: ObjectId = DEFAULT_OBJECT
    ) -> ObjectState:
        """Step for ``duration`` seconds in steps of ``dt`` (poses held); returns
        object ``object_id``'s state."""
        if not (np.isfinite(dt) and dt > 0):
            raise StepError(dt)
        for _ in range(round(duration / dt)):
            self.step(dt)
        return self.object_state(object_id)


def initial_motion(
    x: float, y: float, height: float, velocity: npt.ArrayLike | None
) -> tuple[float, float, float]:
    """``velocity`` as a finite (3,) float tuple (mm/s; None: at rest), checking
    ``height`` ≥ 0 mm; :class:`PlacementError` otherwise."""
    if not (math.isfinite(height) and height >= 0):
        raise PlacementError(x, y, f"height must be a finite number of mm >= 0, got {height!r}")
    if velocity is None:
        return (0.0, 0.0, 0.0)
    v = np.asarray(velocity, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise PlacementError(
            x, y, f"velocity must be 3 finite numbers (mm/s), got shape {v.shape}: {v!r}"
        )
    return (float(v[0]), float(v[1]), float(v[2]))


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
