"""The object bookkeeping of the backends whose objects are point masses.

:class:`~sim.physics.Surface25D` and :class:`~sim.physics.DeformableSurface`
both carry :class:`~sim.physics.point_mass.Body` objects: placing one on the
surface (at rest, dropped from a height, or sliding), reporting its state,
removing it and listing the ids are the same for both and written once here.
A backend supplies the support under a plan point (:meth:`_placement_support`)
and may keep its own per-object data (:meth:`_admit`, :meth:`_discard`).
Units: mm, mm/s, s; array frame.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
import numpy.typing as npt

from sim.physics.base import (
    DEFAULT_OBJECT,
    NoObjectError,
    ObjectId,
    ObjectState,
    PlacementError,
    SurfacePhysics,
    initial_motion,
    placement_point,
)
from sim.physics.objects import ObjectKind, ObjectSpec, object_spec
from sim.physics.point_mass import Body, Vec, scale, sub

__all__ = ["PointMassSurface"]


class PointMassSurface(SurfacePhysics):
    """A surface whose objects are point-mass :class:`Body` s, kept by id.

    Subclasses set ``_t`` (simulated time, s), ``_rng`` and ``_jitter`` (the
    placement noise, mm) and call :meth:`_init_objects` in their constructor.
    """

    _t: float
    _rng: np.random.Generator
    _jitter: float
    _bodies: dict[ObjectId, Body]
    #: The bodies in ascending id order (the stepping order).
    _order: list[Body]

    def _init_objects(self) -> None:
        self._bodies = {}
        self._order = []

    @abstractmethod
    def _placement_support(self, body: Body, x: float, y: float) -> tuple[float, Vec] | None:
        """Support height (mm) and upward unit normal under a new ``body`` at
        (x, y), or None where there is no surface."""

    def _admit(self, body: Body) -> None:
        """Keep the backend's own data for a newly placed ``body`` (default: none)."""

    def _discard(self, object_id: ObjectId) -> None:
        """Drop the backend's own data for a removed object (default: none)."""

    @property
    def time(self) -> float:
        return self._t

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
        spec = spec if spec is not None else object_spec(kind)
        x, y = placement_point(x, y, rng=self._rng, jitter=self._jitter)
        v0 = initial_motion(x, y, height, velocity)
        body = Body(object_id=int(object_id), spec=spec, pos=(x, y, 0.0))
        sup = self._placement_support(body, x, y)
        if sup is None:
            raise PlacementError(x, y, "no surface there (outside the array outline)")
        z, n = sup
        body.pos = (x, y, z + spec.contact_height + height)
        if height > 0:
            body.contact, body.sticking, body.vel = False, False, v0
        elif v0 != (0.0, 0.0, 0.0):
            # Along the surface: the part of v0 in the tangent plane.
            body.vel = sub(v0, scale(n, v0[0] * n[0] + v0[1] * n[1] + v0[2] * n[2]))
            body.sticking = False
        self._admit(body)
        self.contacts.forget(body.object_id)
        self._bodies[body.object_id] = body
        self._order = [self._bodies[i] for i in sorted(self._bodies)]
        return self._state(body)

    def object_state(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        return self._state(self._body(object_id))

    def _state(self, body: Body) -> ObjectState:
        return ObjectState(
            kind=body.spec.kind,
            time=self._t,
            position=np.array(body.pos),
            velocity=np.array(body.absolute_velocity()),
            in_contact=body.contact,
            on_array=body.on_array,
            sticking=body.sticking,
            object_id=body.object_id,
        )

    def remove_object(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        last = self._state(self._body(object_id))
        del self._bodies[object_id]
        self._discard(object_id)
        self._order = [self._bodies[i] for i in sorted(self._bodies)]
        self.contacts.forget(object_id)
        return last

    def object_ids(self) -> tuple[ObjectId, ...]:
        return tuple(b.object_id for b in self._order)

    def _body(self, object_id: ObjectId) -> Body:
        body = self._bodies.get(object_id)
        if body is None:
            raise NoObjectError(object_id, tuple(sorted(self._bodies)))
        return body
