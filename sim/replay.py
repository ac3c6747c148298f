"""Replaying a recorded run into the simulator: the same commands at the same times.

A coordinator's recording (:mod:`tilenet.coordinator.recording`, JSON lines
or MCAP) holds every command set it sent (``commands``: the tiles whose
command changed, with their poses), when it put the array in safe hold
(``safe_hold``), and every object sample the tracker gave it (``track``). A
real run's recording, replayed here, is how the lab compares the simulator
with its hardware:

1. :func:`load_recording` rebuilds the timeline of command sets in force
   (each ``commands`` record updates the tiles it names; a ``safe_hold``
   holds them all) from the first control tick (the first ``state``
   record), and the tracked path;
2. :func:`replay_run` builds the virtual array (real tile agents on the
   simulated bus, the motor model) and the surface physics with the object
   placed, at rest, where the tracker first saw it, and runs a
   :class:`~tilenet.coordinator.Coordinator` whose controller is a
   :class:`ReplayController`: it ignores the object and sends, at each tick,
   the command set the recording had in force at the same time since the
   first tick — open loop, through the same sender (material policy
   ``warn``: the recorded sets were already checked) and the same wire
   protocol;
3. the simulated object is sampled at the tracked times and the plan-view
   distance between the two (mm) is the error over time
   (:class:`ReplayResult`; :func:`plot_replay` draws it).

What cannot match: the tracker's own noise and latency are in the recorded
path, not in the simulated one; vibration amplitude and frequency are not in
the ``commands`` record (they are the controller's settings; given here); a
replayed tick lands on the replay's 20 ms tick grid, up to one tick from
the original. Deterministic in virtual time (:func:`replay`).

Units: mm, s (times from the first control tick), array frame.
"""

from __future__ import annotations

import asyncio
import bisect
import io
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from firmware_proto.session import HostSession
from sim.physics import ObjectKind, ObjectSpec, SurfacePhysics
from sim.physics.backends import make_physics
from sim.surface_loop import SurfaceLoop
from sim.tracking import GroundTruthTracker
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.aliases import NEUTRAL_POSE
from tilenet.control import CommandKind, CommandSet, ControllerConfig, Phase, StepResult
from tilenet.control.state_machine import Controller, ControllerState
from tilenet.coordinator import Coordinator, EventSink, RunRecorder
from tilenet.coordinator.recording import read_mcap_run, read_run
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient
from tilenet.regions import RegionPartition
from tilenet.tracking.base import TrackingState, TrackSample

__all__ = [
    "RecordedRun",
    "RecordingError",
    "ReplayController",
    "ReplayResult",
    "load_recording",
    "plot_replay",
    "replay",
    "replay_run",
]

FloatArray = npt.NDArray[np.float64]


class RecordingError(ValueError):
    """A recording that cannot be replayed: ``what`` was expected, ``got`` what arrived."""

    def __init__(self, source: str, what: str, got: object) -> None:
        self.source, self.what, self.got = source, what, got
        super().__init__(f"{source}: expected {what}, got {got!r}")


@dataclass(frozen=True)
class RecordedRun:
    """A recording as a replay needs it.

    ``rows`` × ``cols`` array; ``t0`` the loop time (s) of the first control
    tick in the recording; ``timeline`` the command sets in force from each
    time (s since ``t0``), in order; ``track`` (N, 4) of (t s since ``t0``, x,
    y, z mm) of every valid tracked sample; ``duration`` s from ``t0`` to the
    last record; ``header`` the recording's header fields.
    """

    rows: int
    cols: int
    t0: float
    timeline: tuple[tuple[float, CommandSet], ...]
    track: FloatArray
    duration: float
    header: dict[str, Any] = field(default_factory=dict)

    def commands_at(self, t: float) -> CommandSet:
        """The command set in force ``t`` s after the first tick (neutral before any)."""
        times = [tt for tt, _ in self.timeline]
        k = bisect.bisect_right(times, t + 1e-9) - 1
        if k < 0:
            return _neutral((self.rows, self.cols))
        return self.timeline[k][1]

    @property
    def start(self) -> tuple[float, float]:
        """Where the tracker first saw the object (x, y) mm."""
        return (float(self.track[0, 1]), float(self.track[0, 2]))


def _neutral(shape: tuple[int, int]) -> CommandSet:
    poses = np.empty((*shape, 3))
    poses[...] = NEUTRAL_POSE
    return CommandSet.move(poses, saturate=True, label="neutral")


def _records(source: str | Path | Iterable[Mapping[str, Any]]) -> tuple[str, list[dict[str, Any]]]:
    if isinstance(source, str | Path):
        path = Path(source)
        try:
            rows = read_mcap_run(path) if path.suffix == ".mcap" else read_run(path)
        except OSError as exc:
            raise RecordingError(str(path), "a readable recording file", str(exc)) from None
        except json.JSONDecodeError as exc:
            raise RecordingError(str(path), "one JSON object per line", str(exc)) from None
        return str(path), rows
    return "recording", [dict(r) for r in source]


def load_recording(
    source: str | Path | Iterable[Mapping[str, Any]],
    *,
    vibrate_amplitude_mm: float = 10.0,
    vibrate_frequency_hz: float = 10.0,
) -> RecordedRun:
    """The :class:`RecordedRun` in a recording file (``.mcap`` or JSON lines)
    or in already parsed records. Vibration amplitude and frequency are the
    recording controller's (not in the record; the paper's by default).

    Raises :class:`RecordingError` for a file that is not a tilenet run, or
    one with no control tick, no command or no tracked sample."""
    name, rows = _records(source)
    header = next((r for r in rows if r.get("kind") == "header"), None)
    if header is None or header.get("format") != "tilenet-run":
        raise RecordingError(name, "a tilenet-run header line", None if header is None else header)
    ticks = [r["t"] for r in rows if r.get("kind") == "state"]
    if not ticks:
        raise RecordingError(name, "at least one control tick (a 'state' record)", 0)
    t0 = float(ticks[0])
    shape = _shape(name, header, rows)
    timeline = _timeline(rows, t0, shape, vibrate_amplitude_mm, vibrate_frequency_hz)
    if not timeline:
        raise RecordingError(name, "at least one 'commands' record", 0)
    track = np.array(
        [
            (r["t"] - t0, r["x"], r["y"], r["z"])
            for r in rows
            if r.get("kind") == "track" and r.get("valid") and r["t"] >= t0 - 1.0
        ],
        dtype=np.float64,
    ).reshape(-1, 4)
    if len(track) == 0:
        raise RecordingError(name, "at least one valid 'track' record", 0)
    end = max(float(r["t"]) for r in rows if isinstance(r.get("t"), int | float))
    fields = {k: v for k, v in header.items() if k not in ("kind", "t")}
    return RecordedRun(shape[0], shape[1], t0, tuple(timeline), track, end - t0, fields)


def _shape(name: str, header: Mapping[str, Any], rows: list[dict[str, Any]]) -> tuple[int, int]:
    if "rows" in header and "cols" in header:
        return (int(header["rows"]), int(header["cols"]))
    tiles = [
        (int(m[0]), int(m[1]))
        for r in rows
        if r.get("kind") == "commands"
        for m in r.get("move", [])
    ]
    if not tiles:
        raise RecordingError(name, "rows and cols in the header, or commands to infer them", None)
    return (max(t[0] for t in tiles) + 1, max(t[1] for t in tiles) + 1)


def _timeline(
    rows: list[dict[str, Any]],
    t0: float,
    shape: tuple[int, int],
    amplitude: float,
    frequency: float,
) -> list[tuple[float, CommandSet]]:
    """The command sets in force, rebuilt from the changes each record names."""
    poses = np.empty((*shape, 3))
    poses[...] = NEUTRAL_POSE
    kinds = np.full(shape, CommandKind.MOVE, dtype=np.int8)
    out: list[tuple[float, CommandSet]] = []
    for r in rows:
        kind = r.get("kind")
        if kind == "commands":
            for row, col, d, p, rr in r.get("move", []):
                poses[row, col] = (d, p, rr)
                kinds[row, col] = CommandKind.MOVE
            for row, col in r.get("vibrate", []):
                kinds[row, col] = CommandKind.VIBRATE
            for row, col in r.get("hold", []):
                kinds[row, col] = CommandKind.HOLD
            label = str(r.get("label", "replayed"))
        elif kind == "event" and r.get("event") == "safe_hold":
            kinds[...] = CommandKind.HOLD
            label = "safe hold"
        else:
            continue
        held = np.where((kinds == CommandKind.HOLD)[..., None], np.nan, poses)
        cmds = CommandSet(
            held.copy(),
            kinds.copy(),
            True,
            f"replay: {label}",
            amplitude if (kinds == CommandKind.VIBRATE).any() else 0.0,
            frequency if (kinds == CommandKind.VIBRATE).any() else 0.0,
        )
        out.append((max(0.0, float(r["t"]) - t0), cmds))
    return out


class ReplayController(Controller):
    """Sends a :class:`RecordedRun`'s command sets at their times, whatever the
    object does (open loop); REACHED once the recording is over, which ends
    the coordinator's run. ``start`` is the loop time of the first tick (None:
    the first :meth:`step`)."""

    def __init__(
        self,
        partition: RegionPartition,
        run: RecordedRun,
        config: ControllerConfig | None = None,
        *,
        start: float | None = None,
    ) -> None:
        super().__init__(partition, run.start, config)
        self.run = run
        self.start = start

    def step(self, now: float, sample: TrackSample | None, tracking: TrackingState) -> StepResult:
        if self.start is None:
            self.start = now
        t = now - self.start
        over = t > self.run.duration
        commands = self.run.commands_at(t)
        phase = Phase.REACHED if over else Phase.MOVING
        seen = tracking.tracking and sample is not None and sample.valid
        state = ControllerState(
            time=now,
            phase=phase,
            object_xy=(sample.x, sample.y) if seen and sample is not None else None,
            region=None,
            region_kind=None,
            next_region=None,
            time_in_region=0.0,
            moving=not over,
            candidate=None,
            distance_mm=None,
            target=self.target,
            target_region=self.target_region,
        )
        return StepResult(state, commands, (), ())


@dataclass
class ReplayResult:
    """The replay of ``recorded``: the simulated object ``simulated`` (N, 4) of
    (t s since the first tick, x, y, z mm) at the tracked times, and the
    plan-view ``error_mm`` (N,) between it and the track."""

    recorded: RecordedRun
    simulated: FloatArray
    error_mm: FloatArray
    physics: str
    object: str
    wall_s: float = 0.0
    #: The replay's own coordinator record (JSON lines).
    record: str = field(default="", repr=False)

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.error_mm**2))) if len(self.error_mm) else math.nan

    @property
    def max_mm(self) -> float:
        return float(np.max(self.error_mm)) if len(self.error_mm) else math.nan

    @property
    def final_mm(self) -> float:
        return float(self.error_mm[-1]) if len(self.error_mm) else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "physics": self.physics,
            "object": self.object,
            "duration_s": self.recorded.duration,
            "samples": len(self.error_mm),
            "rms_mm": self.rms_mm,
            "max_mm": self.max_mm,
            "final_mm": self.final_mm,
            "wall_s": self.wall_s,
            "error": [
                [round(float(t), 4), round(float(e), 3)]
                for t, e in zip(self.simulated[:, 0], self.error_mm, strict=True)
            ],
        }


async def replay_run(
    run: RecordedRun,
    *,
    object: ObjectKind | str,
    physics: str | SurfacePhysics = "sheet",
    geometry: ArrayGeometry | None = None,
    object_params: ObjectSpec | None = None,
    seed: int = 0,
    va_config: VirtualArrayConfig | None = None,
    controller_config: ControllerConfig | None = None,
    track_latency_s: float = 0.0,
) -> ReplayResult:
    """Replay ``run`` on the running loop (see the module docstring).

    ``object`` the kind tracked; ``physics`` a backend name or a built
    backend (same array, neutral, no object); ``geometry`` the array's
    (default: the paper's with the recording's rows and cols);
    ``track_latency_s`` the tracker's capture-to-host latency, if known: a
    sample recorded at t shows the object at t − latency, and is compared
    with the simulation there."""
    import time

    wall0 = time.perf_counter()  # reported only
    geom = geometry or ArrayGeometry()
    if (geom.rows, geom.cols) != (run.rows, run.cols):
        geom = geom.model_copy(update={"rows": run.rows, "cols": run.cols})
    kind = ObjectKind(object)
    sim = make_physics(physics, geom, seed=seed) if isinstance(physics, str) else physics
    sim.place_object(kind, *run.start, spec=object_params)
    base = va_config or VirtualArrayConfig()
    va = VirtualArray(run.rows, run.cols, replace(base, array=geom, seed=seed))
    surface = SurfaceLoop(sim, lambda: va.poses(measured=False), record_hz=100.0)
    tracker = GroundTruthTracker(surface.true_pose, seed=seed)
    cfg = (controller_config or ControllerConfig()).model_copy(update={"material_policy": "warn"})
    ctl = ReplayController(RegionPartition(geom), run, cfg)
    log = io.StringIO()
    async with va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(run.rows, run.cols))
        coord = Coordinator(
            client, tracker, ctl, geom, recorder=RunRecorder(log), events=EventSink(log=False)
        )
        await coord.setup()
        async with surface.feeding() as t0, tracker:
            ctl.start = t0
            await coord.run(max_time_s=run.duration + 1.0)
        surface.advance(asyncio.get_running_loop().time())
    traj = np.asarray(surface.trajectory, dtype=np.float64).reshape(-1, 4)
    simulated, error = _compare(run.track, traj, track_latency_s)
    name = physics if isinstance(physics, str) else type(physics).__name__
    return ReplayResult(
        run, simulated, error, name, kind.value, time.perf_counter() - wall0, log.getvalue()
    )


def _compare(
    track: FloatArray, traj: FloatArray, latency: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """The simulated path (t, x, y, z) at the tracked times less ``latency``
    (linear interpolation; tracked samples after the simulation ended are
    dropped), and the plan-view distance to the track there."""
    keep = track[:, 0] - latency <= traj[-1, 0]
    t = track[keep, 0]
    seen = t - latency
    sim = np.stack([t, *(np.interp(seen, traj[:, 0], traj[:, k]) for k in (1, 2, 3))], -1)
    error = np.hypot(sim[:, 1] - track[keep, 1], sim[:, 2] - track[keep, 2])
    return sim, error


def replay(run: RecordedRun, **options: Any) -> ReplayResult:
    """:func:`replay_run` on a fresh loop in virtual time (deterministic)."""
    return run_virtual(lambda: replay_run(run, **options))


def plot_replay(result: ReplayResult, path: str | Path) -> Path:
    """A figure of ``result``: the tracked and simulated paths in plan view,
    and the error (mm) over time. Needs matplotlib
    (:class:`apps.sim_run_figure.FigureUnavailable`-like ImportError otherwise)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("the replay figure needs matplotlib") from exc
    track, sim = result.recorded.track, result.simulated
    fig, (plan, err) = plt.subplots(1, 2, figsize=(11, 4.5))
    plan.plot(track[:, 1], track[:, 2], lw=1.2, label="tracked")
    plan.plot(sim[:, 1], sim[:, 2], lw=1.2, ls="--", label=f"simulated ({result.physics})")
    plan.plot(*result.recorded.start, "ko", ms=4)
    plan.set_aspect("equal")
    plan.set_xlabel("x (mm)")
    plan.set_ylabel("y (mm)")
    plan.legend(loc="best", fontsize=8)
    plan.set_title(f"{result.object}: tracked vs replayed")
    err.plot(sim[:, 0], result.error_mm, lw=1.0)
    err.set_xlabel("time since the first tick (s)")
    err.set_ylabel("plan-view error (mm)")
    err.set_title(
        f"rms {result.rms_mm:.1f} mm, max {result.max_mm:.1f} mm, final {result.final_mm:.1f} mm"
    )
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
