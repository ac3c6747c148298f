"""The objects of the paper's experiments, as the 2.5D model sees them.

Each object is a point mass at its centroid with a contact model:

* ``SPHERE`` rolls without slipping (solid sphere, I = 2/5·m·r²): its
  acceleration relative to the surface is 5/7 of the tangential pull, less a
  small rolling resistance (:data:`SPHERE_ROLLING_RESISTANCE`).
* ``CUBE``, ``PUCK``, ``TETRAHEDRON`` stick or slip with Coulomb friction.

Sizes are the paper's (Experimental Setup): cube 40 mm, puck Ø70 × 25 mm,
sphere r = 25 mm, tetrahedron with rounded corners, side 20 mm.

Friction: the surface is rubber with a bonded 0.1 mm PVC film chosen to lower
friction. We take μ_s = 0.35 and μ_k = 0.30 for printed-plastic objects on the
film (PVC on hard plastics is commonly quoted at 0.3–0.4 static, kinetic a
little lower); this is an assumption, not a measurement. The friction angle
is atan(0.35) = 19.3°, below the mirror model's largest plate tilt at r = 90
(2 × 15.7° = 31°), so tilting moves sliders, as in the experiments.

``contact_height`` is the centroid's height above the surface (vertical, in
the 2.5D model; mm). ``footprint_radius`` is the radius over which the model averages
the surface slope (mm), so that an object resting across a crease feels the
mean slope of its support rather than the crease's infinite curvature.

Object–object contact (:mod:`sim.physics.contacts`) sees each object as an
upright cylinder: plan-view radius ``contact_radius`` (the shape's bounding
circle: exact for the sphere and the puck; for the cube and the tetrahedron,
whose yaw the point-mass model does not carry, the circumscribed circle, so
contact is detected up to 8.3 mm (cube) / 5.8 mm (tetrahedron) early when
two flat faces meet) from the object's bottom (centroid − ``contact_height``)
up ``height`` mm. ``mass`` (kg) follows from the shape at an assumed density
of 700 kg/m³ for printed PLA with partial infill (solid PLA is 1240 kg/m³;
:data:`OBJECT_DENSITY`): cube 44.8 g, puck 67.4 g, sphere 45.8 g,
tetrahedron 0.66 g, the figures the MuJoCo backend derives from the same
density. Masses only matter for object–object impulses (and the sheet's load
in the deformable model). ``restitution`` is the coefficient of restitution
of an impact between two objects: 0.5 assumed for printed plastic on printed
plastic at the low speeds here (tens of mm/s); not measured. A pair uses the
smaller of its two values. Sensitivity: the count of contacts does not
depend on it; speeds after an impact scale with (1 + e).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

__all__ = [
    "OBJECTS",
    "OBJECT_DENSITY",
    "SPHERE_ROLLING_RESISTANCE",
    "ObjectKind",
    "ObjectSpec",
    "object_spec",
]


class ObjectKind(StrEnum):
    """The objects of the paper's manipulation experiments."""

    CUBE = "cube"
    PUCK = "puck"
    SPHERE = "sphere"
    TETRAHEDRON = "tetrahedron"


@dataclass(frozen=True)
class ObjectSpec:
    """Contact parameters of one object (lengths mm, coefficients dimensionless)."""

    kind: ObjectKind
    contact_height: float
    footprint_radius: float
    rolls: bool
    mu_static: float = 0.35
    mu_kinetic: float = 0.30
    #: Rolling resistance coefficient c (rolling objects only): a torque
    #: c·N·r opposing the rolling, so the ball loses 5/7·c·g_n of acceleration.
    rolling_resistance: float = 0.0
    #: Mass, kg (see the module docstring).
    mass: float = 0.05
    #: Plan-view radius of the bounding cylinder for object–object contact, mm.
    contact_radius: float = 25.0
    #: Height of the bounding cylinder above the object's bottom, mm.
    height: float = 50.0
    #: Coefficient of restitution against another object.
    restitution: float = 0.5

    def __post_init__(self) -> None:
        if not (self.contact_height >= 0 and self.footprint_radius > 0):
            raise ValueError(
                "contact_height must be >= 0 and footprint_radius > 0 mm, got "
                f"{self.contact_height} and {self.footprint_radius}"
            )
        if not (0 <= self.mu_kinetic <= self.mu_static):
            raise ValueError(
                f"friction must satisfy 0 <= mu_kinetic <= mu_static, got "
                f"mu_kinetic={self.mu_kinetic}, mu_static={self.mu_static}"
            )
        if self.rolling_resistance < 0:
            raise ValueError(f"rolling_resistance must be >= 0, got {self.rolling_resistance}")
        if not (self.mass > 0 and self.contact_radius > 0 and self.height > 0):
            raise ValueError(
                "mass (kg), contact_radius and height (mm) must be > 0, got "
                f"{self.mass}, {self.contact_radius} and {self.height}"
            )
        if not (0 <= self.restitution <= 1):
            raise ValueError(f"restitution must be in [0, 1], got {self.restitution}")


_TETRA_SIDE = 20.0
#: Assumed density of the printed objects, kg/m³ (see the module docstring).
OBJECT_DENSITY = 700.0
_CUBE_SIDE, _PUCK_RADIUS, _PUCK_HEIGHT, _SPHERE_RADIUS = 40.0, 35.0, 25.0, 25.0
_MM3 = 1e-9  # m³ per mm³
#: Rolling resistance of the sphere on the sheet (assumed, not measured): with
#: none, a sphere dropped into a strip's sag rolls to and fro forever; 0.02
#: lets it settle within ~7 s, as hysteresis in the rubber would.
SPHERE_ROLLING_RESISTANCE = 0.02

OBJECTS: dict[ObjectKind, ObjectSpec] = {
    # Cube 40 mm: centroid 20 mm up; slope averaged over its half width.
    ObjectKind.CUBE: ObjectSpec(
        ObjectKind.CUBE,
        contact_height=20.0,
        footprint_radius=20.0,
        rolls=False,
        mass=OBJECT_DENSITY * _CUBE_SIDE**3 * _MM3,
        contact_radius=_CUBE_SIDE / math.sqrt(2.0),
        height=_CUBE_SIDE,
    ),
    # Puck Ø70 × 25 mm lying flat.
    ObjectKind.PUCK: ObjectSpec(
        ObjectKind.PUCK,
        contact_height=12.5,
        footprint_radius=35.0,
        rolls=False,
        mass=OBJECT_DENSITY * math.pi * _PUCK_RADIUS**2 * _PUCK_HEIGHT * _MM3,
        contact_radius=_PUCK_RADIUS,
        height=_PUCK_HEIGHT,
    ),
    # Sphere r = 25 mm: a point contact, but its centre rides over a crease
    # along an arc; half the radius is the span over which the slope it feels
    # changes.
    ObjectKind.SPHERE: ObjectSpec(
        ObjectKind.SPHERE,
        contact_height=25.0,
        footprint_radius=12.5,
        rolls=True,
        rolling_resistance=SPHERE_ROLLING_RESISTANCE,
        mass=OBJECT_DENSITY * 4.0 / 3.0 * math.pi * _SPHERE_RADIUS**3 * _MM3,
        contact_radius=_SPHERE_RADIUS,
        height=2.0 * _SPHERE_RADIUS,
    ),
    # Regular tetrahedron, side a = 20 mm, on a face: centroid at a·√(2/3)/4;
    # footprint = circumradius of the face, a/√3.
    ObjectKind.TETRAHEDRON: ObjectSpec(
        ObjectKind.TETRAHEDRON,
        contact_height=_TETRA_SIDE * math.sqrt(2.0 / 3.0) / 4.0,
        footprint_radius=_TETRA_SIDE / math.sqrt(3.0),
        rolls=False,
        mass=OBJECT_DENSITY * _TETRA_SIDE**3 / (6.0 * math.sqrt(2.0)) * _MM3,
        contact_radius=_TETRA_SIDE / math.sqrt(3.0),
        height=_TETRA_SIDE * math.sqrt(2.0 / 3.0),
    ),
}


def object_spec(kind: ObjectKind | str) -> ObjectSpec:
    """The default :class:`ObjectSpec` of ``kind`` (name or enum).

    Raises ``ValueError`` naming the known kinds for an unknown name."""
    try:
        return OBJECTS[ObjectKind(kind)]
    except ValueError:
        known = ", ".join(k.value for k in ObjectKind)
        raise ValueError(f"object kind must be one of {known}, got {kind!r}") from None
