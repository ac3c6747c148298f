"""Object–object contact: the counter every backend keeps, and the point-mass model's impacts.

Counting
--------
:class:`ContactCounter` is fed, once per step, the pairs of objects touching
at that time; a pair that touches now and did not at the previous step is
one *contact* (an :class:`ObjectContact` event, with time, ids, place and
closing speed). A recording asserts "no two objects touched" with
``physics.contacts.count == 0``; ``touching`` is the set of pairs in contact
now.

The point-mass model's contact (:func:`resolve_contacts`)
---------------------------------------------------------
Objects are upright cylinders in this test: plan-view radius
``contact_radius`` (the shape's bounding circle), from the object's bottom
(centroid − ``contact_height``) up ``height`` mm
(:class:`~sim.physics.ObjectSpec`). Two objects touch when their plan
distance is below the sum of radii and their vertical extents overlap. The
contact normal is horizontal, along the line between the centroids in plan.
At each touching pair, in ascending id order:

* **position** — the overlap is removed along the normal, shared in
  inverse proportion to the masses, so objects never pass through each other;
* **impulse** — if they approach along the normal, a Newton impulse with
  restitution e (the smaller of the pair's ``restitution``) reverses their
  relative normal velocity to −e times its value; linear momentum of the pair
  is conserved exactly. No tangential (friction) impulse between objects, and
  no spin: the point-mass model carries none.
* **rolling objects** — a rolling ball struck at centre height first skids,
  then rolls again at ``u₀ + 5/7·Δu`` (its angular momentum about the contact
  point is kept while surface friction acts; the classic billiard-ball
  result), so a rolling body gets 5/7 of its impulse's velocity change; the
  other 2/7 goes to the surface through friction. Momentum of the pair is then
  conserved only for sliders.

Resting contact (objects pushed into each other by the surface) is the same
rule each step: the overlap is removed and the approach stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from sim.physics.point_mass import Body, Vec, add, dot, scale, sub

__all__ = ["ContactCounter", "ObjectContact", "resolve_contacts", "touching_pair"]

FloatArray = npt.NDArray[np.float64]
Pair = tuple[int, int]


@dataclass(frozen=True)
class ObjectContact:
    """The onset of a contact between objects ``a`` < ``b`` at ``time`` (s):
    ``position`` (3,) mm, array frame, the point between them; ``closing_speed``
    mm/s, their approach speed along the contact normal (0 when they were
    pushed together slowly)."""

    time: float
    a: int
    b: int
    position: FloatArray
    closing_speed: float


@dataclass
class ContactCounter:
    """Object–object contacts of one surface (see the module docstring)."""

    events: list[ObjectContact] = field(default_factory=list)
    touching: frozenset[Pair] = frozenset()

    @property
    def count(self) -> int:
        """Contacts (onsets) so far."""
        return len(self.events)

    def update(self, time: float, now: dict[Pair, tuple[Vec, float]]) -> None:
        """The pairs touching at ``time``, each with its contact point (mm) and
        closing speed (mm/s); records the ones that were not touching before."""
        for pair in sorted(now.keys() - self.touching):
            point, speed = now[pair]
            self.events.append(ObjectContact(time, pair[0], pair[1], np.array(point), speed))
        self.touching = frozenset(now)

    def forget(self, object_id: int) -> None:
        """Drop a removed object from the pairs touching now (its events stay)."""
        self.touching = frozenset(p for p in self.touching if object_id not in p)


def touching_pair(a: Body, b: Body) -> tuple[Vec, float, float] | None:
    """(unit plan normal from a to b, plan distance, overlap) if ``a`` and ``b``
    touch (see the module docstring), else None. mm."""
    sa, sb = a.spec, b.spec
    dx, dy = b.pos[0] - a.pos[0], b.pos[1] - a.pos[1]
    reach = sa.contact_radius + sb.contact_radius
    d2 = dx * dx + dy * dy
    if d2 >= reach * reach:
        return None
    bottom_a = a.pos[2] - sa.contact_height
    bottom_b = b.pos[2] - sb.contact_height
    if bottom_a >= bottom_b + sb.height or bottom_b >= bottom_a + sa.height:
        return None
    d = math.sqrt(d2)
    # Coincident centroids: separate along x, deterministically.
    n = (dx / d, dy / d, 0.0) if d > 0.0 else (1.0, 0.0, 0.0)
    return n, d, reach - d


def resolve_contacts(bodies: list[Body], counter: ContactCounter, time: float) -> None:
    """Separate and bounce every touching pair of ``bodies`` (ascending id order)
    and tell ``counter`` which pairs touched (see the module docstring)."""
    now: dict[Pair, tuple[Vec, float]] = {}
    for i, a in enumerate(bodies):
        for b in bodies[i + 1 :]:
            hit = touching_pair(a, b)
            if hit is None:
                continue
            n, _, overlap = hit
            closing = _collide(a, b, n, overlap)
            mid = scale(add(a.pos, b.pos), 0.5)
            now[(a.object_id, b.object_id)] = (mid, closing)
    counter.update(time, now)


def _collide(a: Body, b: Body, n: Vec, overlap: float) -> float:
    """Push ``a`` and ``b`` apart along ``n`` and exchange the impulse; returns
    the closing speed along ``n`` before the impact (≥ 0, mm/s)."""
    wa, wb = 1.0 / a.spec.mass, 1.0 / b.spec.mass
    share_a, share_b = wa / (wa + wb), wb / (wa + wb)
    a.pos = sub(a.pos, scale(n, overlap * share_a))
    b.pos = add(b.pos, scale(n, overlap * share_b))
    a.patch = b.patch = None
    ua, ub = a.absolute_velocity(), b.absolute_velocity()
    approach = dot(sub(ub, ua), n)
    if approach >= 0.0:
        return 0.0
    e = min(a.spec.restitution, b.spec.restitution)
    impulse = -(1.0 + e) * approach / (wa + wb)  # kg·mm/s
    _kick(a, scale(n, -impulse * wa))
    _kick(b, scale(n, impulse * wb))
    return -approach


def _kick(body: Body, dv: Vec) -> None:
    """Change ``body``'s velocity by ``dv`` (5/7 of it for a rolling body in contact)."""
    if body.spec.rolls and body.contact:
        dv = scale(dv, 5.0 / 7.0)
    body.vel = add(body.vel, dv)
    body.sticking = False
