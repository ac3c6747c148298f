"""Several objects' tasks: who goes where, from a TOML file or ``--object`` values.

A task file (every key but the objects' ``kind`` and ``target`` optional)::

    mode = "parallel"            # or "sequential": one object moves at a time
    on_arrival = "park"          # or "remove": a delivered object leaves the array

    [controllers]                # controller per object kind (default "paper")
    sphere = "paper"

    [[object]]
    id = 1                       # tracker rigid-body id (default 1, 2, … in file order)
    kind = "cube"
    start = [-391.5, 391.5]      # mm, array frame (simulation: where it is put)
    target = [391.5, -391.5]     # mm, array frame
    controller = "paper"         # overrides [controllers]
    arrive_s = 0.0               # simulation: when it is put on the array (s)

On the command line an object is ``KIND[#ID][@X,Y]->X,Y`` (:func:`parse_object`),
e.g. ``cube#2@-130.5,130.5->130.5,-130.5``: kind, optional rigid-body id after
``#``, optional start after ``@``, target after ``->`` (mm, array frame). The
form reads as "kind at start to target" and needs no quoting in a shell.

:meth:`FleetTask.check` checks a task against an array: every point on it, ids
unique, no two objects starting on regions that share a tile (each must be
able to hold its own), and no two parking on such targets. Every failure is a
:class:`TaskError` (a :class:`~tilenet.geometry.ConfigError`) with one line per
problem.

Units: mm, array frame (x east, y north); times s.
"""

from __future__ import annotations

import itertools
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from tilenet.aliases import TileIndex
from tilenet.cooperative import footprint
from tilenet.geometry import ConfigError, read_toml, validate_config
from tilenet.regions import RegionId, RegionPartition

__all__ = [
    "FleetTask",
    "ObjectTask",
    "TaskError",
    "load_task_file",
    "parse_object",
]

Point = tuple[float, float]

_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)"
_OBJECT = re.compile(
    rf"^(?P<kind>[A-Za-z][\w-]*)(?:#(?P<id>\d+))?"
    rf"(?:@(?P<sx>{_NUM}),(?P<sy>{_NUM}))?->(?P<tx>{_NUM}),(?P<ty>{_NUM})$"
)


class TaskError(ConfigError):
    """A task (file or ``--object``) that cannot be run."""


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class ObjectTask(_Model):
    """One object: ``id`` (its tracker rigid-body id and physics id), ``kind``,
    ``start`` (optional for a real run: the tracker says), ``target``, its
    ``controller`` by name (None: by kind), ``arrive_s`` (simulation: when it is
    put on the array, s; None: at the start)."""

    id: int = Field(ge=0)
    kind: str = Field(pattern=r"^[A-Za-z][\w-]*$")
    start: Point | None = None
    target: Point
    controller: str | None = None
    arrive_s: float | None = Field(None, ge=0)


class FleetTask(_Model):
    """Every object of a run and how they share the array (see the module docstring)."""

    mode: Literal["parallel", "sequential"] = "parallel"
    on_arrival: Literal["park", "remove"] = "park"
    controllers: dict[str, str] = Field(default_factory=dict)
    objects: tuple[ObjectTask, ...] = Field(min_length=1)

    @field_validator("objects", mode="before")
    @classmethod
    def _default_ids(cls, value: Any) -> Any:
        """Objects without an ``id`` get 1, 2, … by position (after the largest given)."""
        if not isinstance(value, list | tuple):
            return value
        given = [o.get("id") for o in value if isinstance(o, dict)]
        nxt = itertools.count(max([i for i in given if isinstance(i, int)], default=0) + 1)
        out = []
        for o in value:
            if isinstance(o, dict) and "id" not in o:
                o = {**o, "id": next(nxt)}
            out.append(o)
        return out

    @model_validator(mode="after")
    def _unique_ids(self) -> FleetTask:
        ids = [o.id for o in self.objects]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"object ids must be unique, got {dup} more than once")
        return self

    def check(self, partition: RegionPartition, *, need_start: bool = True) -> None:
        """Raise :class:`TaskError` unless the task fits ``partition``'s array."""
        problems = []
        x0, x1, y0, y1 = partition.outline
        where = f"x in [{x0:.1f}, {x1:.1f}], y in [{y0:.1f}, {y1:.1f}] mm"
        for o in self.objects:
            if o.start is None and need_start:
                problems.append(f"object {o.id}: a start point is needed (mm, array frame)")
            for name, pt in (("start", o.start), ("target", o.target)):
                if pt is not None and partition.region_at(*pt) is None:
                    problems.append(
                        f"object {o.id}: {name} {pt} is off the array: expected {where}"
                    )
        if not problems:
            problems += self._overlaps(partition)
        if problems:
            raise TaskError("the task", problems)

    def _overlaps(self, partition: RegionPartition) -> list[str]:
        problems = []
        present = [o for o in self.objects if o.start is not None and o.arrive_s is None]
        for a, b in itertools.combinations(present, 2):
            ra, rb, shared = _sharing(partition, a.start, b.start)
            if shared:
                problems.append(
                    f"objects {a.id} and {b.id} start on {ra} and {rb}, which share tile(s) "
                    f"{sorted(shared)}: expected starts on regions with no tile in common"
                )
        if self.on_arrival == "park":
            for a, b in itertools.combinations(self.objects, 2):
                ra, rb, shared = _sharing(partition, a.target, b.target)
                if shared:
                    problems.append(
                        f"objects {a.id} and {b.id} park on {ra} and {rb}, which share tile(s) "
                        f"{sorted(shared)}: expected targets with no tile in common "
                        "(or on_arrival = 'remove')"
                    )
        return problems


def _sharing(
    partition: RegionPartition, a: Point | None, b: Point | None
) -> tuple[RegionId | None, RegionId | None, frozenset[TileIndex]]:
    """The regions of two points (on the array) and the tiles they share."""
    ra = None if a is None else partition.region_at(*a)
    rb = None if b is None else partition.region_at(*b)
    if ra is None or rb is None:
        return ra, rb, frozenset()
    return ra, rb, footprint(ra) & footprint(rb)


def parse_object(text: str, *, default_id: int) -> ObjectTask:
    """``KIND[#ID][@X,Y]->X,Y`` → :class:`ObjectTask` (id ``default_id`` if not given).

    Raises :class:`ValueError` with what was expected.
    """
    m = _OBJECT.match("".join(text.split()))
    if m is None:
        raise ValueError(
            f"expected KIND[#ID][@X,Y]->X,Y (e.g. cube#2@-130.5,130.5->130.5,-130.5), got {text!r}"
        )
    start = None if m["sx"] is None else (float(m["sx"]), float(m["sy"]))
    return ObjectTask(
        id=int(m["id"]) if m["id"] is not None else default_id,
        kind=m["kind"],
        start=start,
        target=(float(m["tx"]), float(m["ty"])),
    )


def load_task_file(path: str | Path) -> FleetTask:
    """Read a :class:`FleetTask` from TOML (``[[object]]`` tables); raises
    :class:`TaskError` naming the file and the field."""
    try:
        data = read_toml(path)
        if "objects" in data:
            raise TaskError(str(path), ["objects: expected [[object]] tables, got 'objects'"])
        if not data.get("object"):
            raise TaskError(str(path), ["expected at least one [[object]] table"])
        data["objects"] = data.pop("object")
        return validate_config(FleetTask, data, str(path))
    except ConfigError as exc:
        raise TaskError(exc.source, exc.problems) from None
