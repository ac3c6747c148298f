"""Surface physics: the manipulated object on the array's plates and material.

:class:`SurfacePhysics` is the interface; :class:`Surface25D` the default
numpy-only backend (:mod:`sim.physics.model25d`).
"""

from sim.physics.base import (
    NoObjectError,
    ObjectState,
    PhysicsError,
    PlacementError,
    PoseArrayError,
    StepError,
    SurfacePhysics,
)
from sim.physics.model25d import GRAVITY, NEUTRAL_POSE, Surface25D
from sim.physics.objects import OBJECTS, ObjectKind, ObjectSpec, object_spec
from sim.physics.surface import PieceKind, SurfaceGeometry

__all__ = [
    "GRAVITY",
    "NEUTRAL_POSE",
    "OBJECTS",
    "NoObjectError",
    "ObjectKind",
    "ObjectSpec",
    "ObjectState",
    "PhysicsError",
    "PieceKind",
    "PlacementError",
    "PoseArrayError",
    "StepError",
    "Surface25D",
    "SurfaceGeometry",
    "SurfacePhysics",
    "object_spec",
]
