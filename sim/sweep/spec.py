"""A sweep file (TOML) and the runs it stands for.

A sweep is a grid of closed-loop runs: tasks (an object, or several, with their
starts and targets) × starts × seeds × values of controller, object or run
parameters. File form (paths relative to the file)::

    [sweep]
    name = "manipulation"              # output files out/sweep/<name>.*
    config = "../docs/sim_controller.toml"   # controller config of every task
    seeds = [0]                        # default seeds of every task
    [sweep.set]                        # fixed parameters of every run
    noise_mm = 0.3
    [sweep.grid]                       # every run once per value (outermost)
    phi_meaning = ["polar", "plate_tilt"]

    [[task]]                           # one object, point to point
    name = "cube"
    label = "cube → (150.5, −110.5) (2×2)"
    array = "2x2"
    object = "cube"
    starts = [[-130.5, 130.5], [130.5, 130.5]]
    target = [150.5, -110.5]           # or targets = [[x, y], ...] (legs in order)
    seeds = "start"                    # seed = the start's index (or a list)
    timeout_s = 60
    [task.set]                         # this task's fixed parameters
    "controller.centring.phi_max_rad" = 0.15
    [task.grid]                        # this task's grid (inside the sweep's)
    "object.mu_static" = [0.3, 0.35, 0.4]

    [[task]]                           # one object round a cycle
    name = "puck-cycle"
    object = "puck"
    cycle = "tiles"                    # or "material"; cycles = 3; start: the last waypoint

    [[task]]                           # several objects (tilenet.tasks.FleetTask)
    name = "parallel-4x4-k2"
    array = "4x4"
    mode = "parallel"                  # or "sequential"; on_arrival = "park" | "remove"
    objects = [{ kind = "cube", start = [-391.5, 391.5], target = [391.5, -391.5] }]

Parameters (``set`` and ``grid`` keys): ``seed``, ``physics``, ``phi_meaning``,
``timeout_s``, ``noise_mm``, ``latency_s``, ``pose_rate_hz``, ``tracker_hz``,
``controller_name`` (one object), ``mode``, ``on_arrival`` and
``one_at_a_time`` (several), and dotted keys ``controller.<field>[.<field>…]``
(the :class:`~tilenet.control.ControllerConfig`: ``controller.dwell_s``,
``controller.centring.kp_rad_per_mm``,
``controller.planning.transition.inter_tile_to_tile``, …) and
``object.<field>`` (the object's :class:`~sim.physics.ObjectSpec`:
``mu_static``, ``mu_kinetic``, ``rolling_resistance``, ``mass``,
``restitution``; one object).

:func:`load_sweep` validates the file and every run it expands to (a
:class:`~tilenet.geometry.ConfigError` naming the file and the problem);
:meth:`Sweep.jobs` gives the runs as :class:`Job` values: a JSON-able
``params`` mapping that fixes the run completely
(:func:`sim.sweep.runner.run_job` builds the run from it alone) and ``key``,
the hash of ``params`` — the same run under any engine, and the identity by
which a restarted sweep skips the runs it has finished.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from sim.closed_loop import cycle_targets
from sim.physics import object_spec
from tilenet.control import ControllerConfig, load_controller_config
from tilenet.geometry import ArrayGeometry, ConfigError, read_toml, validate_config
from tilenet.regions import RegionPartition
from tilenet.tasks import FleetTask

__all__ = ["RUN_KEYS", "Job", "Sweep", "SweepTask", "load_sweep"]

Point = tuple[float, float]

#: Plain run parameters a ``set`` or ``grid`` may name (besides controller.* and object.*).
RUN_KEYS = (
    "seed",
    "physics",
    "phi_meaning",
    "timeout_s",
    "noise_mm",
    "latency_s",
    "pose_rate_hz",
    "tracker_hz",
    "controller_name",
    "mode",
    "on_arrival",
    "one_at_a_time",
)
_OBJECT_KEYS = ("mu_static", "mu_kinetic", "rolling_resistance", "mass", "restitution")
_DEFAULTS: dict[str, Any] = {
    "physics": "25d",
    "phi_meaning": None,
    "noise_mm": 0.0,
    "latency_s": 0.0,
    "pose_rate_hz": 100.0,
    "tracker_hz": 120.0,
    "controller_name": None,
}
_SIZE = re.compile(r"^(\d+)[xX](\d+)$")


def _check_key(key: str) -> str:
    if key in RUN_KEYS:
        return key
    if key.startswith("controller.") and len(key) > len("controller."):
        return key
    if key.startswith("object.") and key[len("object.") :] in _OBJECT_KEYS:
        return key
    raise ValueError(
        f"unknown parameter {key!r}: expected one of {', '.join(RUN_KEYS)}, "
        f"controller.<field>[.<field>], or object.<{'|'.join(_OBJECT_KEYS)}>"
    )


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class _Params(_Model):
    set: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)

    @field_validator("set")
    @classmethod
    def _set_keys(cls, value: dict[str, Any]) -> dict[str, Any]:
        for key in value:
            _check_key(key)
        return value

    @field_validator("grid")
    @classmethod
    def _grid_keys(cls, value: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in value.items():
            _check_key(key)
            if not values:
                raise ValueError(f"grid {key!r} needs at least one value")
        return value


class SweepHeader(_Params):
    """The ``[sweep]`` table."""

    name: str = Field(pattern=r"^[\w.-]+$")
    config: str | None = None
    seeds: tuple[int, ...] = (0,)


class SweepTask(_Params):
    """One ``[[task]]``: one object (``object`` with ``start``/``starts`` and
    ``target``/``targets``/``cycle``) or several (``objects``)."""

    name: str = Field(pattern=r"^[\w.-]+$")
    label: str | None = None
    array: str = Field("2x2", pattern=r"^\d+[xX]\d+$")
    object: Literal["cube", "puck", "sphere", "tetrahedron"] | None = None
    start: Point | None = None
    starts: tuple[Point, ...] | None = None
    target: Point | None = None
    targets: tuple[Point, ...] | None = None
    cycle: Literal["tiles", "material"] | None = None
    cycles: int = Field(3, ge=1)
    objects: tuple[dict[str, Any], ...] | None = None
    mode: Literal["parallel", "sequential"] = "parallel"
    on_arrival: Literal["park", "remove"] = "park"
    one_at_a_time: bool = False
    controllers: dict[str, str] = Field(default_factory=dict)
    seeds: tuple[int, ...] | Literal["start"] | None = None
    timeout_s: float | None = Field(None, gt=0)
    config: str | None = None

    @model_validator(mode="after")
    def _one_form(self) -> SweepTask:
        if (self.object is None) == (self.objects is None):
            raise ValueError("give either object (one object) or objects (several)")
        if self.object is not None:
            goals = [x for x in (self.target, self.targets, self.cycle) if x is not None]
            if len(goals) != 1:
                raise ValueError("a one-object task needs exactly one of target, targets, cycle")
            if self.start is not None and self.starts is not None:
                raise ValueError("give start or starts, not both")
            if self.cycle is None and self.start is None and not self.starts:
                raise ValueError("a point-to-point task needs start or starts")
        elif any(x is not None for x in (self.start, self.starts, self.target, self.targets)):
            raise ValueError("a several-object task gives starts and targets in objects")
        return self

    @property
    def rows_cols(self) -> tuple[int, int]:
        m = _SIZE.match(self.array)
        assert m is not None
        return int(m[1]), int(m[2])


@dataclass(frozen=True)
class Job:
    """One run: ``key`` (hash of ``params``), ``name`` (readable), ``params``."""

    key: str
    name: str
    params: Mapping[str, Any]


def job_key(params: Mapping[str, Any]) -> str:
    """The identity of a run: the first 16 hex digits of the SHA-1 of its params."""
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep file: its header, tasks and where it was read from."""

    header: SweepHeader
    tasks: tuple[SweepTask, ...]
    source: Path

    @property
    def name(self) -> str:
        return self.header.name

    def jobs(
        self,
        *,
        only: Sequence[str] = (),
        max_starts: int | None = None,
        max_seeds: int | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> list[Job]:
        """Every run, in order: sweep grid (outermost), task, task grid, start, seed.

        ``only`` keeps the named tasks; ``max_starts`` and ``max_seeds`` keep the
        first starts and seeds of each task (a quick pass); ``overrides`` sets
        parameters of every run (as ``set`` does, above everything else)."""
        extra = dict(overrides or {})
        for key in extra:
            _check_key(key)
        out: list[Job] = []
        for outer in _product(self.header.grid):
            for task in self.tasks:
                if only and task.name not in only:
                    continue
                for inner in _product(task.grid):
                    grid = {**outer, **inner}
                    out.extend(self._task_jobs(task, grid, extra, max_starts, max_seeds))
        return out

    def _task_jobs(
        self,
        task: SweepTask,
        grid: Mapping[str, Any],
        extra: Mapping[str, Any],
        max_starts: int | None,
        max_seeds: int | None,
    ) -> Iterator[Job]:
        values = {**self.header.set, **task.set, **grid, **extra}
        base = self._base_params(task, values)
        starts = _starts(task)[: max_starts or None]
        for k, start in enumerate(starts):
            seeds: Sequence[int]
            seeds = (k,) if task.seeds == "start" else task.seeds or self.header.seeds
            if "seed" in values:
                seeds = (int(values["seed"]),)
            for seed in seeds[: max_seeds or None]:
                params = {**base, "seed": seed, "grid": dict(grid)}
                if start is not None:
                    params["start"] = list(start)
                    params["start_index"] = k
                name = "/".join(
                    [task.name, *(f"{key}={v}" for key, v in grid.items())]
                    + ([f"start{k}"] if start is not None else [])
                    + [f"seed{seed}"]
                )
                yield Job(job_key(params), name, params)

    def _base_params(self, task: SweepTask, values: Mapping[str, Any]) -> dict[str, Any]:
        rows, cols = task.rows_cols
        config = self._config(task, values)
        plain = {k: values.get(k, _DEFAULTS.get(k)) for k in RUN_KEYS if k != "seed"}
        params: dict[str, Any] = {
            "task": task.name,
            "label": task.label or task.name,
            "array": [rows, cols],
            "timeout_s": float(values.get("timeout_s", task.timeout_s or 120.0)),
            "controller": config.model_dump(mode="json"),
            **{k: plain[k] for k in ("physics", "phi_meaning", "noise_mm", "latency_s")},
            "pose_rate_hz": plain["pose_rate_hz"],
            "tracker_hz": plain["tracker_hz"],
        }
        if task.objects is not None:
            fleet = FleetTask.model_validate(
                {
                    "mode": values.get("mode", task.mode),
                    "on_arrival": values.get("on_arrival", task.on_arrival),
                    "controllers": task.controllers,
                    "objects": list(task.objects),
                }
            )
            params.update(
                kind="several",
                fleet=fleet.model_dump(mode="json"),
                one_at_a_time=bool(values.get("one_at_a_time", task.one_at_a_time)),
            )
            return params
        assert task.object is not None
        obj = {k[len("object.") :]: v for k, v in values.items() if k.startswith("object.")}
        params.update(
            kind="single",
            object=task.object,
            targets=[list(t) for t in _targets(task)],
            task_label=_task_label(task),
            controller_name=plain["controller_name"],
            object_params=obj or None,
        )
        return params

    def _config(self, task: SweepTask, values: Mapping[str, Any]) -> ControllerConfig:
        path = task.config or self.header.config
        base = (
            load_controller_config(self.source.parent / path)
            if path is not None
            else ControllerConfig()
        )
        overrides = {
            k[len("controller.") :]: v for k, v in values.items() if k.startswith("controller.")
        }
        if not overrides:
            return base
        data = copy.deepcopy(base.model_dump())
        for dotted, v in overrides.items():
            _set_dotted(data, dotted.split("."), v)
        return validate_config(ControllerConfig, data, f"{self.source} (task {task.name})")


def _product(grid: Mapping[str, Sequence[Any]]) -> Iterator[dict[str, Any]]:
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, combo, strict=True))


def _set_dotted(data: dict[str, Any], path: list[str], value: Any) -> None:
    node = data
    for part in path[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            raise ValueError(f"controller.{'.'.join(path)}: {part!r} is not a table of the config")
        node = child
    node[path[-1]] = value


def _starts(task: SweepTask) -> list[Point | None]:
    if task.starts:
        return list(task.starts)
    if task.start is not None:
        return [task.start]
    if task.cycle is not None:
        return [_targets(task)[-1]]
    return [None]  # several objects: their starts are in the objects


def _targets(task: SweepTask) -> list[Point]:
    if task.cycle is not None:
        rows, cols = task.rows_cols
        part = RegionPartition(ArrayGeometry(rows=rows, cols=cols))
        return [(float(x), float(y)) for x, y in cycle_targets(part, task.cycle, task.cycles)]
    if task.targets:
        return list(task.targets)
    assert task.target is not None
    return [task.target]


def _task_label(task: SweepTask) -> str:
    if task.cycle is not None:
        mode = "tile-to-tile" if task.cycle == "tiles" else "material"
        return f"{mode} cycle ×{task.cycles}"
    last = _targets(task)[-1]
    return f"point to ({last[0]}, {last[1]})"


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file; every run it expands to is built once, so a bad
    value anywhere is a :class:`~tilenet.geometry.ConfigError` now, not mid-sweep."""
    source = Path(path)
    data = read_toml(source)
    unknown = sorted(set(data) - {"sweep", "task"})
    if unknown:
        raise ConfigError(
            str(source), [f"unknown table(s) {unknown}: expected [sweep] and [[task]]"]
        )
    header = validate_config(SweepHeader, data.get("sweep", {}), f"{source} [sweep]")
    raw_tasks = data.get("task")
    if not isinstance(raw_tasks, list) or not raw_tasks:
        raise ConfigError(str(source), ["expected at least one [[task]] table"])
    tasks = []
    for k, raw in enumerate(raw_tasks, 1):
        name = raw.get("name", f"#{k}") if isinstance(raw, dict) else f"#{k}"
        tasks.append(validate_config(SweepTask, raw, f"{source} [[task]] {name}"))
    names = [t.name for t in tasks]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(str(source), [f"task names must be unique, got {dup} twice"])
    sweep = Sweep(header, tuple(tasks), source)
    try:
        jobs = sweep.jobs()
    except (ValueError, ValidationError) as exc:
        raise ConfigError(str(source), [str(exc).splitlines()[0]]) from None
    for job in jobs:
        try:
            check_params(job.params)
        except (ValueError, ValidationError) as exc:
            first = str(exc).splitlines()[0]
            raise ConfigError(str(source), [f"run {job.name}: {first}"]) from None
    return sweep


def check_params(params: Mapping[str, Any]) -> None:
    """Build what :func:`~sim.sweep.runner.run_job` would build, without running it;
    ``ValueError`` (or :class:`~sim.surface_loop.ClosedLoopError`) when it cannot."""
    from sim.sweep.runner import build_spec

    spec = build_spec(params)
    spec.validate()
    if params["kind"] == "single" and params.get("object_params"):
        dataclasses.replace(object_spec(params["object"]), **params["object_params"])
