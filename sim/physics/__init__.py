"""Surface physics: the manipulated objects on the array's plates and material.

:class:`SurfacePhysics` is the interface (several objects by id, their
contacts, the sheet mesh); :class:`Surface25D` the default numpy-only backend
(:mod:`sim.physics.model25d`); :func:`sim.physics.backends.make_physics`
builds any backend by name. The model, its parameters and their validation:
``docs/physics.md``.
"""

from sim.physics.base import (
    DEFAULT_OBJECT,
    NoObjectError,
    ObjectId,
    ObjectState,
    PhysicsError,
    PlacementError,
    PoseArrayError,
    StepError,
    SurfacePhysics,
)
from sim.physics.contacts import ContactCounter, ObjectContact
from sim.physics.meshes import SheetMesh
from sim.physics.model25d import GRAVITY, NEUTRAL_POSE, Surface25D
from sim.physics.objects import OBJECTS, ObjectKind, ObjectSpec, object_spec
from sim.physics.surface import PieceKind, SurfaceGeometry

__all__ = [
    "DEFAULT_OBJECT",
    "GRAVITY",
    "NEUTRAL_POSE",
    "OBJECTS",
    "ContactCounter",
    "NoObjectError",
    "ObjectContact",
    "ObjectId",
    "ObjectKind",
    "ObjectSpec",
    "ObjectState",
    "PhysicsError",
    "PieceKind",
    "PlacementError",
    "PoseArrayError",
    "SheetMesh",
    "StepError",
    "Surface25D",
    "SurfaceGeometry",
    "SurfacePhysics",
    "object_spec",
]
