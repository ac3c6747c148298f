"""A point-mass object on a surface: its state and one time step of its motion.

The dynamics of :mod:`sim.physics.model25d` (read its module docstring for the
model), written against a *support* function so that any surface that can say
"height and upward normal under plan point (x, y)" can carry objects: the
2.5D height field, or the deformable sheet. Each :class:`Body` keeps the
surface velocity ``v_s`` and acceleration ``a_s`` under it, which the surface
updates as it moves.

Vectors on this path are plain float 3-tuples: numpy calls on 3-vectors cost
more than the arithmetic. Units: mm, mm/s, mm/s², s; array frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from sim.physics.objects import ObjectSpec

__all__ = [
    "Body",
    "Support",
    "Vec",
    "add",
    "dot",
    "footprint_slope",
    "leave_array",
    "normal_from_slope",
    "scale",
    "step_airborne",
    "step_contact",
    "step_fallen",
    "sub",
]

Vec = tuple[float, float, float]
#: Support height (mm) and upward unit normal under the body's plan position
#: (x, y), or None when that point is off the surface.
Support = Callable[["Body", float, float], "tuple[float, Vec] | None"]


@dataclass(slots=True)
class Body:
    """One object. ``vel`` is relative to the surface while in ``contact``, else
    absolute; ``v_s``/``a_s`` the surface velocity/acceleration under it;
    ``patch`` (x, y, z, gx, gy) the local support plane last sampled and
    ``hints`` the surface pieces last found under its footprint samples
    (backend bookkeeping); ``material`` the backend's handle on the material
    point under it (e.g. (piece, s, t)), None when not located."""

    object_id: int
    spec: ObjectSpec
    pos: Vec
    vel: Vec = (0.0, 0.0, 0.0)
    contact: bool = True
    on_array: bool = True
    sticking: bool = True
    v_s: Vec = (0.0, 0.0, 0.0)
    a_s: Vec = (0.0, 0.0, 0.0)
    patch: tuple[float, float, float, float, float] | None = None
    hints: list[int] = field(default_factory=lambda: [-1] * 5)
    material: tuple[int, float, float] | None = None

    def absolute_velocity(self) -> Vec:
        """Velocity in the array frame, mm/s."""
        return add(self.vel, self.v_s) if self.contact else self.vel


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec, k: float) -> Vec:
    return (a[0] * k, a[1] * k, a[2] * k)


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def step_contact(b: Body, dt: float, g: float, support: Support) -> None:
    """One step of a body resting on, sliding or rolling over the surface."""
    spec = b.spec
    x, y = b.pos[0], b.pos[1]
    sup = support(b, x, y)
    if sup is None:
        leave_array(b)
        return
    _, n = sup
    pull = (-b.a_s[0], -b.a_s[1], -g - b.a_s[2])
    pull_n = dot(pull, n)
    g_n = -pull_n
    if g_n < 0.0:
        _launch(b)
        return
    f = sub(pull, scale(n, pull_n))
    v_new, b.sticking = _tangential(spec, _redirect(b.vel, n), f, g_n, dt)
    nx, ny = x + v_new[0] * dt, y + v_new[1] * dt
    sup = support(b, nx, ny)
    if sup is None:
        b.pos = (nx, ny, b.pos[2])
        b.vel = v_new
        leave_array(b)
        return
    z, n2 = sup
    b.pos = (nx, ny, z + spec.contact_height)
    b.vel = _redirect(v_new, n2)


def _tangential(spec: ObjectSpec, v: Vec, f: Vec, g_n: float, dt: float) -> tuple[Vec, bool]:
    """New velocity relative to the surface and whether static friction holds,
    for tangential pull ``f`` and normal load ``g_n`` (per unit mass)."""
    f_mag = math.sqrt(dot(f, f))
    speed = math.sqrt(dot(v, v))
    mu_s, mu_k = spec.mu_static * g_n, spec.mu_kinetic * g_n
    if spec.rolls and speed == 0.0 and f_mag <= spec.rolling_resistance * g_n:
        return (0.0, 0.0, 0.0), True  # resting: the pull does not overcome rolling resistance
    if spec.rolls and 2.0 / 7.0 * f_mag <= mu_s:
        v_new = add(v, scale(f, 5.0 / 7.0 * dt))
        if spec.rolling_resistance > 0 and speed > 0:
            # Rolling resistance as a torque c·N·r: 5/7 of c·g_n comes off.
            v_new = _decelerate(v_new, v, speed, 5.0 / 7.0 * spec.rolling_resistance * g_n * dt)
        return v_new, False
    if speed == 0.0:
        if f_mag <= mu_s:
            return (0.0, 0.0, 0.0), True
        return scale(f, (1.0 - mu_k / f_mag) * dt), False
    return _decelerate(add(v, scale(f, dt)), v, speed, mu_k * dt), False


def step_airborne(b: Body, dt: float, g: float, support: Support) -> None:
    """One ballistic step; lands (inelastically along the normal) on the surface."""
    vx, vy, vz = b.vel
    vz -= g * dt
    b.vel = (vx, vy, vz)
    b.pos = (b.pos[0] + vx * dt, b.pos[1] + vy * dt, b.pos[2] + vz * dt)
    sup = support(b, b.pos[0], b.pos[1])
    if sup is None:
        leave_array(b)
        return
    z, n = sup
    rest = z + b.spec.contact_height
    if b.pos[2] <= rest:
        b.pos = (b.pos[0], b.pos[1], rest)
        v_rel = sub(b.vel, b.v_s)
        b.vel = sub(v_rel, scale(n, dot(v_rel, n)))
        b.contact = True


def step_fallen(b: Body, dt: float, g: float) -> None:
    """One step of a body that has left the array: it falls to the floor (z = 0) and stays."""
    floor = b.spec.contact_height
    if b.pos[2] <= floor:
        b.vel = (0.0, 0.0, 0.0)
        return
    vx, vy, vz = b.vel
    vz -= g * dt
    x, y, z = b.pos[0] + vx * dt, b.pos[1] + vy * dt, b.pos[2] + vz * dt
    if z <= floor:
        z, vx, vy, vz = floor, 0.0, 0.0, 0.0
    b.pos, b.vel = (x, y, z), (vx, vy, vz)


def _launch(b: Body) -> None:
    b.vel = add(b.vel, b.v_s)
    b.contact = False
    b.sticking = False


def leave_array(b: Body) -> None:
    """The body's centroid has left the surface's outline: it now falls."""
    if b.contact:
        b.vel = add(b.vel, b.v_s)
    b.contact = False
    b.on_array = False
    b.sticking = False


def _redirect(v: Vec, n: Vec) -> Vec:
    """``v`` turned into the tangent plane of unit normal ``n``, keeping its speed.

    The normal force of a curved surface does no work: it turns the velocity
    but does not shorten it, as a bare projection would (losing ~20 % of a
    rolling sphere's energy per few seconds in a strip's sag)."""
    vn = dot(v, n)
    t = sub(v, scale(n, vn))
    tt = dot(t, t)
    if tt == 0.0:
        return t
    return scale(t, math.sqrt((tt + vn * vn) / tt))


def _decelerate(v_new: Vec, v_old: Vec, speed_old: float, dv: float) -> Vec:
    """Take ``dv`` (mm/s) off ``v_new`` opposite the old motion; stop rather than reverse."""
    out = sub(v_new, scale(v_old, dv / speed_old))
    if dot(out, v_old) <= 0.0:
        return (0.0, 0.0, 0.0)
    return out


def footprint_slope(hc: float, hp: float, hm: float, rho: float) -> float:
    """dz/dx from samples at +ρ and −ρ, one-sided where one is off the surface (NaN)."""
    plus, minus = not math.isnan(hp), not math.isnan(hm)
    if plus and minus:
        return (hp - hm) / (2.0 * rho)
    if plus:
        return (hp - hc) / rho
    if minus:
        return (hc - hm) / rho
    return 0.0


def normal_from_slope(gx: float, gy: float) -> Vec:
    """Upward unit normal of the plane with slopes dz/dx = gx, dz/dy = gy."""
    k = 1.0 / math.sqrt(gx * gx + gy * gy + 1.0)
    return (-gx * k, -gy * k, k)
