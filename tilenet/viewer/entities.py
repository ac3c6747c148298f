"""What the viewer logs: entity paths, the values logged at them, and where they go.

The scene (:mod:`tilenet.viewer.scene`) turns a run's records into *entity
values* — small frozen shapes (:class:`Boxes`, :class:`Mesh`, :class:`Lines`,
:class:`Points`, :class:`Ellipsoids`, :class:`Cylinders`), time-series samples
(:class:`Scalars`) and log lines (:class:`Text`) — logged at an entity path and
a time on a :class:`ViewBackend`. A backend draws them: Rerun
(:mod:`tilenet.viewer.rerun_backend`), animation frames
(:mod:`tilenet.viewer.animation`), or :class:`MemoryBackend`, which keeps
everything for tests. The values are backend-neutral so that the live view,
the replay, the animation and the tests all read the one picture.

Frames and units: every position is in the array frame (x east, y north, z up,
mm, origin at the array centre's base plane); quaternions are (x, y, z, w),
rotating an entity's local frame into the array frame; colours RGBA 0–255.
Times are seconds from the run's first record (:attr:`ViewBackend.set_time`).

Entity tree (see ``docs/viewer.md`` for types and rates)::

    world/array              outline of the array surface (static)
    world/regions            the regions, coloured by the state machine (on change)
    world/plates             every tile's plate from FK of measured joint angles
    world/sheet              the sheet surface from the physics (simulation only)
    world/objects/<key>      each object's true shape and position (simulation only)
    world/tracked/<key>      where the tracker sees each object
    world/trail/<key>        the tracked path so far
    world/targets/<key>      each object's target
    world/route/<key>        the planned route through region centres
    timeline/distance/<key>  tracked distance to target, mm
    timeline/joints/rRcC     a tile's measured joint angles and setpoints, rad
    timeline/link            requests sent, retransmissions, unanswered, link errors
    log                      phase changes, region entries, link and tile events
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

__all__ = [
    "ARRAY",
    "LINK",
    "LOG",
    "PLATES",
    "REGIONS",
    "SHEET",
    "Boxes",
    "Cylinders",
    "Ellipsoids",
    "EntityValue",
    "FanoutBackend",
    "Lines",
    "Logged",
    "MemoryBackend",
    "Mesh",
    "NullBackend",
    "Points",
    "Scalars",
    "Text",
    "ViewBackend",
    "distance_path",
    "joints_path",
    "object_path",
    "route_path",
    "target_path",
    "tracked_path",
    "trail_path",
]

FloatArray = npt.NDArray[np.float64]
Colours = npt.NDArray[np.uint8]

ARRAY = "world/array"
REGIONS = "world/regions"
PLATES = "world/plates"
SHEET = "world/sheet"
LINK = "timeline/link"
LOG = "log"


def object_path(key: str) -> str:
    """The true object ``key`` (simulation)."""
    return f"world/objects/{key}"


def tracked_path(key: str) -> str:
    """Where the tracker sees object ``key``."""
    return f"world/tracked/{key}"


def trail_path(key: str) -> str:
    """The tracked path of object ``key`` so far."""
    return f"world/trail/{key}"


def target_path(key: str) -> str:
    """The current target of object ``key``."""
    return f"world/targets/{key}"


def route_path(key: str) -> str:
    """The planned route of object ``key``."""
    return f"world/route/{key}"


def distance_path(key: str) -> str:
    """Object ``key``'s tracked distance to its target (mm) over time."""
    return f"timeline/distance/{key}"


def joints_path(row: int, col: int) -> str:
    """Tile (row, col)'s joint angles over time."""
    return f"timeline/joints/r{row}c{col}"


@dataclass(frozen=True, eq=False)
class Boxes:
    """Boxes: ``centres`` (N, 3) mm, ``half_sizes`` (N, 3) mm along the box axes,
    ``quaternions`` (N, 4) xyzw or None (axis-aligned), ``colours`` (N, 4) or
    None, ``labels`` one per box or empty; ``solid`` filled, else wireframe."""

    centres: FloatArray
    half_sizes: FloatArray
    quaternions: FloatArray | None = None
    colours: Colours | None = None
    labels: tuple[str, ...] = ()
    solid: bool = True


@dataclass(frozen=True, eq=False)
class Mesh:
    """Triangles: ``vertices`` (N, 3) mm, ``faces`` (F, 3) indices,
    ``vertex_colours`` (N, 4) or None."""

    vertices: FloatArray
    faces: npt.NDArray[np.intp]
    vertex_colours: Colours | None = None


@dataclass(frozen=True, eq=False)
class Lines:
    """Polylines: ``strips`` each (k, 3) mm, ``colours`` (S, 4) or None,
    ``radius`` mm, ``labels`` one per strip or empty."""

    strips: tuple[FloatArray, ...]
    colours: Colours | None = None
    radius: float = 1.0
    labels: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Points:
    """Points: ``positions`` (N, 3) mm, ``colours`` (N, 4) or None, ``radius`` mm."""

    positions: FloatArray
    colours: Colours | None = None
    radius: float = 5.0
    labels: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Ellipsoids:
    """Ellipsoids (spheres): ``centres`` (N, 3) and ``half_sizes`` (N, 3), mm."""

    centres: FloatArray
    half_sizes: FloatArray
    colours: Colours | None = None
    labels: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Cylinders:
    """Upright cylinders: ``centres`` (N, 3) mm, ``lengths`` (N,) and ``radii`` (N,) mm."""

    centres: FloatArray
    lengths: FloatArray
    radii: FloatArray
    colours: Colours | None = None
    labels: tuple[str, ...] = ()


@dataclass(frozen=True)
class Scalars:
    """One sample of a group of time series: ``values`` and their ``names`` (same length)."""

    values: tuple[float, ...]
    names: tuple[str, ...]


@dataclass(frozen=True)
class Text:
    """One log line at ``level`` ("info", "warning", "error")."""

    text: str
    level: str = "info"


EntityValue = Boxes | Mesh | Lines | Points | Ellipsoids | Cylinders | Scalars | Text


class ViewBackend(Protocol):
    """Where entity values go. ``set_time(t)`` sets the time (s from the run's
    first record) of the values logged after it; ``log(path, value, static=)``
    logs one value (``static``: valid at every time, e.g. the array outline);
    ``flush()`` hands on anything buffered; ``close()`` ends the view."""

    def set_time(self, t: float) -> None: ...

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None: ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Logged:
    """One logged value: at ``path``, time ``t`` (None when static)."""

    path: str
    t: float | None
    value: EntityValue


@dataclass
class MemoryBackend:
    """Keeps every logged value in order (:attr:`logged`) — for tests and tools."""

    logged: list[Logged] = field(default_factory=list)
    _t: float | None = None
    closed: bool = False

    def set_time(self, t: float) -> None:
        self._t = t

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None:
        self.logged.append(Logged(path, None if static else self._t, value))

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True

    def by_path(self) -> dict[str, list[Logged]]:
        """The logged values grouped by entity path, each in logging order."""
        out: dict[str, list[Logged]] = defaultdict(list)
        for item in self.logged:
            out[item.path].append(item)
        return dict(out)

    def paths(self) -> set[str]:
        """Every entity path logged at least once."""
        return {item.path for item in self.logged}


class FanoutBackend:
    """Every call to each of ``backends`` in turn (a live viewer and an animation at once)."""

    def __init__(self, *backends: ViewBackend) -> None:
        self.backends = backends

    def set_time(self, t: float) -> None:
        for b in self.backends:
            b.set_time(t)

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None:
        for b in self.backends:
            b.log(path, value, static=static)

    def flush(self) -> None:
        for b in self.backends:
            b.flush()

    def close(self) -> None:
        for b in self.backends:
            b.close()


class NullBackend:
    """Draws nothing: a scene fed only so that its feeds' records reach a recording."""

    def set_time(self, t: float) -> None:
        pass

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass
