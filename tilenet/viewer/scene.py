"""The one code path of the viewer: run records → entity values on a backend.

:class:`Scene` is fed records (:class:`~tilenet.viewer.records.Record`) in the
order they were produced — live from a run (:mod:`tilenet.viewer.tap`) or read
back from a recording — and logs what they show on a
:class:`~tilenet.viewer.entities.ViewBackend`. It keeps only what a picture
needs: the array's geometry, every tile's last measured joint angles, each
object's phase, regions, route, target and trail, and the error counters.
Handlers are a table keyed by record kind (event records by event name), so
each kind's effect is one small function.

What is drawn from which record (entity paths in :mod:`tilenet.viewer.entities`):

* ``header`` / ``scene`` / ``array_ready``: the geometry → the array outline
  and the region map (static), objects' shapes, starts and targets;
* ``plates`` (simulation, pose rate) and ``tile_state`` (the coordinator's
  state poll): the plates, by FK of the measured joint angles (re-logged when
  an angle or a colour changed), and the joint timelines (measured vs
  setpoint, or vs the move's target);
* ``objects`` (simulation, tracker rate): each object's true shape;
* ``track``: the tracked position, its trail and the distance to target;
* ``state`` and ``region_entered``: region colours (current region by phase,
  next, rest of the route, visited) and the route line;
* ``commands``: which tiles serve which object (plate colours);
* ``sheet`` (simulation): the sheet surface from the physics;
* ``link`` and the error events (``no_reply``, ``link_dead``, ``refused``, …):
  the link timeline; every ``event`` record also becomes a log line.

Times: each record's ``t`` (loop s) is logged as ``t − t₀``, t₀ the first
record's time, on the live run and on its replay alike.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionPartition
from tilenet.viewer import entities as ent
from tilenet.viewer.entities import Lines, Mesh, Points, Scalars, Text, ViewBackend
from tilenet.viewer.records import Record
from tilenet.viewer.records import geometry_field as _geometry_from
from tilenet.viewer.records import grid_field as _grid
from tilenet.viewer.records import point_field as _point
from tilenet.viewer.records import text_or_none as _text_or_none
from tilenet.viewer.records import tile_field as _tile
from tilenet.viewer.shapes import (
    NEXT_COLOUR,
    PHASE_COLOURS,
    PLATE_COLOUR,
    PLATE_DEAD_COLOUR,
    ROUTE_COLOUR,
    TARGET_COLOUR,
    VISITED_COLOUR,
    ObjectShape,
    object_colour,
    object_value,
    plate_boxes,
    region_boxes,
    route_height,
)

__all__ = ["DEFAULT_OBJECT_KEY", "Scene"]

FloatArray = npt.NDArray[np.float64]
#: The object key of records without an ``object`` field (single-object runs).
DEFAULT_OBJECT_KEY = "0"
_SHEET_COLOURS = np.array([[96, 125, 139, 255], [236, 196, 150, 235], [222, 180, 135, 235]])
_LINK_SERIES = ("requests sent", "retransmissions", "unanswered (no_reply)", "link/tile errors")
_ERROR_EVENTS = ("link_dead", "tile_dead", "refused", "deadline", "request_failed", "link_down")


@dataclass
class _ObjectView:
    """What the scene knows about one object."""

    index: int
    shape: ObjectShape = field(default_factory=ObjectShape)
    target: tuple[float, float] | None = None
    phase: str = "STARTING"
    region: str | None = None
    next: str | None = None
    route: tuple[str, ...] = ()
    visited: list[str] = field(default_factory=list)
    trail: list[tuple[float, float, float]] = field(default_factory=list)
    trail_logged_t: float = -math.inf


class Scene:
    """Turns records into entity values on ``backend`` (see the module docstring).

    ``joint_period_s``: shortest time between two joint-timeline samples of a
    tile from ``plates`` records (s; ``tile_state`` samples are always kept);
    ``trail_period_s``: how often the trail is re-logged (s); ``trail_points``:
    the most points a trail keeps.
    """

    def __init__(
        self,
        backend: ViewBackend,
        *,
        joint_period_s: float = 0.04,
        trail_period_s: float = 0.1,
        trail_points: int = 4000,
    ) -> None:
        self.backend = backend
        self.joint_period_s = joint_period_s
        self.trail_period_s = trail_period_s
        self.trail_points = trail_points
        self.geometry: ArrayGeometry | None = None
        self.partition: RegionPartition | None = None
        self.t0: float | None = None
        self.now = 0.0
        self.objects: dict[str, _ObjectView] = {}
        self.counts: Counter[str] = Counter()
        self.link: dict[str, float] = {}
        self._theta: FloatArray = np.full((0, 0, 3), np.nan)
        self._yaw: npt.NDArray[np.int64] = np.zeros((0, 0), np.int64)
        self._dead: set[tuple[int, int]] = set()
        self._serving: dict[tuple[int, int], str] = {}
        self._faces: npt.NDArray[np.intp] | None = None
        self._face_kind: npt.NDArray[np.int64] | None = None
        self._regions_sig: object = None
        self._joint_t: float = -math.inf
        self._plates_logged: (
            tuple[FloatArray, npt.NDArray[np.uint8], npt.NDArray[np.int64]] | None
        ) = None
        self._handlers: Mapping[str, Callable[[Record], None]] = {
            "header": self._on_header,
            "scene": self._on_scene,
            "target": self._on_target,
            "track": self._on_track,
            "state": self._on_state,
            "commands": self._on_commands,
            "tile_state": self._on_tile_state,
            "plates": self._on_plates,
            "objects": self._on_objects,
            "sheet": self._on_sheet,
            "link": self._on_link,
            "outcome": self._on_outcome,
            "event": self._on_event,
        }
        self._event_handlers: Mapping[str, Callable[[Record], None]] = {
            "array_ready": self._on_array_ready,
            "region_entered": self._on_region_entered,
            "no_reply": self._on_error,
            "tile_dead": self._on_tile_dead,
            "tile_alive": self._on_tile_alive,
            **{name: self._on_error for name in _ERROR_EVENTS if name != "tile_dead"},
        }

    # ------------------------------------------------------------------ input

    def handle(self, record: Record) -> None:
        """Log what ``record`` shows; kinds the scene does not draw are ignored."""
        if record.t is not None and math.isfinite(record.t):
            if self.t0 is None:
                self.t0 = record.t
            self.now = record.t - self.t0
            self.backend.set_time(self.now)
        elif self.t0 is None:
            # What comes before the first timed record (a recording's header) is shown
            # from the start, as the live run showed it: at time 0, not timeless.
            self.backend.set_time(0.0)
        handler = self._handlers.get(record.kind)
        if handler is not None:
            handler(record)

    def handle_all(self, records: Iterable[Record]) -> int:
        """:meth:`handle` every record in order; returns how many."""
        n = 0
        for rec in records:
            self.handle(rec)
            n += 1
        self.backend.flush()
        return n

    # ------------------------------------------------------------------ geometry

    def set_geometry(self, geometry: ArrayGeometry) -> None:
        """Use ``geometry`` from now on; (re)draw the static outline and the region map."""
        if geometry == self.geometry:
            return  # a recording's header, then its scene record: drawn once, as live
        same = self.geometry is not None and (
            (self.geometry.rows, self.geometry.cols) == (geometry.rows, geometry.cols)
        )
        self.geometry = geometry
        self.partition = RegionPartition(geometry)
        if not same:
            self._theta = np.full((geometry.rows, geometry.cols, 3), np.nan)
        self._plates_logged = None
        self._yaw = np.array(
            [
                [geometry.yaw_turns(r, c) for c in range(geometry.cols)]
                for r in range(geometry.rows)
            ],
            dtype=np.int64,
        )
        x0, x1, y0, y1 = self.partition.outline
        outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]], float)
        self.backend.log(ent.ARRAY, Lines((outline,), radius=1.5), static=True)
        self._regions_sig = None
        self._log_regions()

    def _need_geometry(self) -> ArrayGeometry:
        if self.geometry is None:
            self.set_geometry(ArrayGeometry())
        assert self.geometry is not None
        return self.geometry

    def _on_header(self, rec: Record) -> None:
        f = rec.fields
        geom = _geometry_from(f)
        if geom is not None:
            self.set_geometry(geom)
        target = _point(f.get("target"))
        if target is not None:
            self._set_target(DEFAULT_OBJECT_KEY, target)
        self._add_objects(f.get("objects"))

    def _on_scene(self, rec: Record) -> None:
        geom = _geometry_from(rec.fields)
        if geom is not None:
            self.set_geometry(geom)
        self._add_objects(rec.fields.get("objects"))

    def _on_array_ready(self, rec: Record) -> None:
        grid = rec.fields.get("grid")
        if self.geometry is None and isinstance(grid, list) and len(grid) == 2:
            self.set_geometry(ArrayGeometry(rows=int(grid[0]), cols=int(grid[1])))

    def _add_objects(self, objects: object) -> None:
        if not isinstance(objects, list):
            return
        for item in objects:
            if not isinstance(item, dict):
                continue
            key = str(item.get("key", DEFAULT_OBJECT_KEY))
            obj = self._object(key)
            obj.shape = ObjectShape.from_fields(item)
            targets = item.get("targets")
            first = _point(targets[0]) if isinstance(targets, list) and targets else None
            if obj.target is None and first is not None:
                self._set_target(key, first)

    # ------------------------------------------------------------------ objects

    def _object(self, key: str) -> _ObjectView:
        obj = self.objects.get(key)
        if obj is None:
            obj = self.objects[key] = _ObjectView(index=len(self.objects))
        return obj

    @staticmethod
    def _key(rec: Record) -> str:
        key = rec.fields.get("object")
        return DEFAULT_OBJECT_KEY if key is None else str(key)

    def _set_target(self, key: str, xy: tuple[float, float]) -> None:
        obj = self._object(key)
        if obj.target == xy:
            return  # shown already (a recording's header, then its scene record)
        obj.target = xy
        z = route_height(self._need_geometry())
        self.backend.log(
            ent.target_path(key),
            Points(
                np.array([[xy[0], xy[1], z]]),
                colours=np.array([TARGET_COLOUR], np.uint8),
                radius=8.0,
                labels=(f"target {key}",),
            ),
        )

    def _on_target(self, rec: Record) -> None:
        x, y = rec.fields.get("x"), rec.fields.get("y")
        if isinstance(x, int | float) and isinstance(y, int | float):
            self._set_target(self._key(rec), (float(x), float(y)))

    def _on_track(self, rec: Record) -> None:
        f = rec.fields
        if not f.get("valid", True) or not all(isinstance(f.get(k), int | float) for k in "xyz"):
            return
        key = self._key(rec)
        obj = self._object(key)
        p = (float(f["x"]), float(f["y"]), float(f["z"]))
        col = np.array([object_colour(obj.index)], np.uint8)
        self.backend.log(ent.tracked_path(key), Points(np.array([p]), colours=col, radius=6.0))
        obj.trail.append(p)
        if len(obj.trail) > self.trail_points:
            del obj.trail[: len(obj.trail) - self.trail_points]
        if self.now - obj.trail_logged_t >= self.trail_period_s and len(obj.trail) > 1:
            obj.trail_logged_t = self.now
            self.backend.log(
                ent.trail_path(key), Lines((np.array(obj.trail),), colours=col, radius=1.5)
            )
        if obj.target is not None:
            dist = math.hypot(p[0] - obj.target[0], p[1] - obj.target[1])
            self.backend.log(ent.distance_path(key), Scalars((dist,), ("distance to target, mm",)))

    def _on_objects(self, rec: Record) -> None:
        items = rec.fields.get("objects")
        if not isinstance(items, list):
            return
        for item in items:
            if not isinstance(item, dict) or not all(
                isinstance(item.get(k), int | float) for k in "xyz"
            ):
                continue
            key = str(item.get("key", DEFAULT_OBJECT_KEY))
            obj = self._object(key)
            pos = (float(item["x"]), float(item["y"]), float(item["z"]))
            value = object_value(
                obj.shape, pos, object_colour(obj.index), f"{obj.shape.kind} {key}"
            )
            self.backend.log(ent.object_path(key), value)

    # ------------------------------------------------------------------ the state machine

    def _on_state(self, rec: Record) -> None:
        obj = self._object(self._key(rec))
        f = rec.fields
        obj.phase = str(f.get("phase", obj.phase))
        obj.region = _text_or_none(f.get("region"))
        obj.next = _text_or_none(f.get("next"))
        self._log_regions()

    def _on_region_entered(self, rec: Record) -> None:
        key = self._key(rec)
        obj = self._object(key)
        f = rec.fields
        prev = _text_or_none(f.get("previous"))
        if prev is not None and (not obj.visited or obj.visited[-1] != prev):
            obj.visited.append(prev)
        path = f.get("path")
        obj.route = tuple(str(r) for r in path) if isinstance(path, list) else ()
        obj.region = _text_or_none(f.get("region"))
        self._log_route(key, obj)
        self._log_regions()

    def _log_route(self, key: str, obj: _ObjectView) -> None:
        part = self.partition
        if part is None or not obj.route:
            return
        z = route_height(self._need_geometry())
        try:
            pts = np.array([(*part.region(r).centre, z) for r in obj.route])
        except (KeyError, ValueError):
            return  # a region of another geometry: nothing sensible to draw
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        col = np.array([object_colour(obj.index)], np.uint8)
        self.backend.log(ent.route_path(key), Lines((pts,), colours=col, radius=3.0))

    def _log_regions(self) -> None:
        if self.partition is None:
            return
        fills: dict[str, tuple[int, int, int, int]] = {}
        for obj in self.objects.values():
            for r in obj.visited:
                fills[r] = VISITED_COLOUR
            for r in obj.route:
                fills[r] = ROUTE_COLOUR
            if obj.next is not None:
                fills[obj.next] = NEXT_COLOUR
            if obj.region is not None:
                fills[obj.region] = PHASE_COLOURS.get(obj.phase, NEXT_COLOUR)
        sig = tuple(sorted(fills.items()))
        if sig == self._regions_sig:
            return
        self._regions_sig = sig
        self.backend.log(ent.REGIONS, region_boxes(self.partition, fills))

    # ------------------------------------------------------------------ tiles

    def _on_commands(self, rec: Record) -> None:
        key = self._key(rec)
        f = rec.fields
        self._serving = {t: k for t, k in self._serving.items() if k != key}
        # The state machine's "neutral" set lays every plate flat: it serves no object.
        moves = [] if f.get("label") == "neutral" else (f.get("move") or [])
        for item in [*moves, *(f.get("vibrate") or [])]:
            if isinstance(item, list) and len(item) >= 2:
                self._serving[(int(item[0]), int(item[1]))] = key
        if self.geometry is not None:
            self._log_plates()  # the colours (an array's plates move only at state polls)

    def _plate_colours(self) -> npt.NDArray[np.uint8]:
        geom = self._need_geometry()
        out = np.empty((geom.rows, geom.cols, 4), np.uint8)
        out[...] = PLATE_COLOUR
        for (r, c), key in self._serving.items():
            obj = self.objects.get(key)
            if obj is not None and r < geom.rows and c < geom.cols:
                out[r, c] = object_colour(obj.index)
        for r, c in self._dead:
            if r < geom.rows and c < geom.cols:
                out[r, c] = PLATE_DEAD_COLOUR
        return out

    def _log_plates(self) -> None:
        """Log the plates, unless nothing changed since the last time (at rest the
        encoders read the same counts: the picture would be the same)."""
        geom = self._need_geometry()
        colours = self._plate_colours()
        last = self._plates_logged
        if (
            last is not None
            and np.array_equal(last[0], self._theta, equal_nan=True)
            and np.array_equal(last[1], colours)
            and np.array_equal(last[2], self._yaw)
        ):
            return
        self._plates_logged = (self._theta.copy(), colours, self._yaw.copy())
        self.backend.log(ent.PLATES, plate_boxes(self._theta, self._yaw, geom, colours))

    def _on_plates(self, rec: Record) -> None:
        geom = self._need_geometry()
        theta = _grid(rec.fields.get("theta_measured"), geom)
        if theta is None:
            return
        self._theta = theta
        self._log_plates()
        if self.now - self._joint_t < self.joint_period_s:
            return
        self._joint_t = self.now
        setpoint = _grid(rec.fields.get("theta_setpoint"), geom)
        for r in range(geom.rows):
            for c in range(geom.cols):
                self._log_joints(r, c, "measured", theta[r, c])
                if setpoint is not None:
                    self._log_joints(r, c, "setpoint", setpoint[r, c])

    def _log_joints(self, r: int, c: int, what: str, values: npt.ArrayLike) -> None:
        v = np.asarray(values, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(v)):
            return
        names = tuple(f"θ{k} {what}, rad" for k in (1, 2, 3))
        self.backend.log(
            f"{ent.joints_path(r, c)}/{what}", Scalars(tuple(float(x) for x in v), names)
        )

    def _on_tile_state(self, rec: Record) -> None:
        geom = self._need_geometry()
        f = rec.fields
        tile = _tile(f.get("tile"), geom)
        theta = f.get("theta_measured")
        if tile is None or not (isinstance(theta, list) and len(theta) == 3):
            return
        r, c = tile
        self._theta[r, c] = [np.nan if v is None else float(v) for v in theta]
        self._learn_yaw(r, c, f.get("pose"))
        self._log_plates()
        self._log_joints(r, c, "measured", self._theta[r, c])
        target = f.get("theta_target")
        if isinstance(target, list) and len(target) == 3 and None not in target:
            self._log_joints(r, c, "target", target)

    def _learn_yaw(self, r: int, c: int, pose: object) -> None:
        """Take the tile's mount from its own report: it gives δ in the array frame,
        FK of its joints gives δ in its own frame (only when tilted enough to tell)."""
        if not (isinstance(pose, list) and len(pose) == 3 and None not in pose):
            return
        from tilenet.kinematics import pose_from_joint_angles

        geom = self._need_geometry()
        d_tile, phi, _ = pose_from_joint_angles(np.nan_to_num(self._theta[r, c]), geom.tile)
        if float(phi) < 0.05 or float(pose[1]) < 0.05:
            return
        turns = round(((float(pose[0]) - float(d_tile)) % (2 * math.pi)) / (math.pi / 2)) % 4
        self._yaw[r, c] = turns

    def _on_tile_dead(self, rec: Record) -> None:
        tile = _tile(rec.fields.get("tile"), self._need_geometry())
        if tile is not None:
            self._dead.add(tile)
        self._on_error(rec)

    def _on_tile_alive(self, rec: Record) -> None:
        tile = _tile(rec.fields.get("tile"), self._need_geometry())
        if tile is not None:
            self._dead.discard(tile)
        self._on_error(rec)

    def _on_sheet(self, rec: Record) -> None:
        f = rec.fields
        faces, kind = f.get("faces"), f.get("face_kind")
        if isinstance(faces, list):
            self._faces = np.asarray(faces, dtype=np.intp).reshape(-1, 3)
        if isinstance(kind, list):
            self._face_kind = np.asarray(kind, dtype=np.int64)
        verts = f.get("vertices")
        if self._faces is None or not isinstance(verts, list) or not verts:
            return
        v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
        colours = None
        if self._face_kind is not None and len(self._face_kind) == len(self._faces):
            vk = np.zeros(len(v), np.int64)
            vk[self._faces.ravel()] = np.repeat(self._face_kind, 3)
            colours = _SHEET_COLOURS[np.clip(vk, 0, 2)].astype(np.uint8)
        self.backend.log(ent.SHEET, Mesh(v, self._faces, colours))

    # ------------------------------------------------------------------ links and events

    def _on_link(self, rec: Record) -> None:
        for k, v in rec.fields.items():
            if isinstance(v, int | float):
                self.link[k] = float(v)
        self._log_link()

    def _log_link(self) -> None:
        errors = sum(self.counts[name] for name in _ERROR_EVENTS)
        values = (
            self.link.get("sent", 0.0),
            self.link.get("retransmissions", 0.0),
            float(self.counts["no_reply"]),
            float(errors),
        )
        self.backend.log(ent.LINK, Scalars(values, _LINK_SERIES))

    def _on_error(self, rec: Record) -> None:
        name = str(rec.fields.get("event", rec.kind))
        if name in ("no_reply", *_ERROR_EVENTS):
            self.counts[name] += 1
            self._log_link()
        if name in ("tile_dead", "tile_alive"):
            self._log_plates()

    def _on_event(self, rec: Record) -> None:
        name = str(rec.fields.get("event", ""))
        level = _EVENT_LEVELS.get(name, "info")
        body = ", ".join(f"{k}={_short(v)}" for k, v in rec.fields.items() if k != "event")
        self.backend.log(ent.LOG, Text(f"{name}: {body}", level))
        handler = self._event_handlers.get(name)
        if handler is not None:
            handler(rec)

    def _on_outcome(self, rec: Record) -> None:
        f = rec.fields
        obj = self._object(self._key(rec))
        obj.phase = str(f.get("phase", obj.phase))
        verdict = "reached" if f.get("reached") else "NOT reached"
        self.backend.log(ent.LOG, Text(f"outcome: {verdict}, {f.get('reason', '')}"))
        self._log_regions()

    def close(self) -> None:
        """Flush and close the backend."""
        self.backend.flush()
        self.backend.close()


_EVENT_LEVELS: Mapping[str, str] = {
    "no_reply": "warning",
    "refused": "warning",
    "deadline": "warning",
    "link_down": "warning",
    "request_failed": "warning",
    "tile_dead": "error",
    "link_dead": "error",
}


def _short(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 120 else text[:117] + "..."
