"""The controller's settings: what a user may tune, validated on load.

Everything here is a plain pydantic model so a bad value in a TOML file gets a
precise :class:`~tilenet.geometry.ConfigError`. Units are in the field names
(``_s`` seconds, ``_mm`` millimetres, ``_rad`` radians, ``_hz`` hertz).

TOML form (every key optional; sections match the nested models)::

    dwell_s = 0.5
    material_policy = "saturate"       # warn | saturate | refuse
    pose_table = "my_table.toml"       # default: the paper's table
    phi_meaning = "plate_tilt"         # overrides the table file's own

    [centring]
    kp_rad_per_mm = 0.004

    [runtime]
    tick_s = 0.02

    [planning.transition]              # tilenet.planning.PlanningWeights
    centre_to_inter_tile = 2.0
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from tilenet.geometry import PlateModel, read_toml, validate_config
from tilenet.planning import PlanningWeights
from tilenet.pose_table import CanonicalPoseTable, default_pose_table, load_pose_table

__all__ = [
    "CentringGains",
    "ControllerConfig",
    "MaterialPolicy",
    "RuntimeConfig",
    "load_controller_config",
]

MaterialPolicy = Literal["warn", "saturate", "refuse"]
"""What the coordinator does when a command set would overstretch the material:
``warn`` logs and sends it anyway (the tiles' own strain check may then nack);
``saturate`` blends the offending tiles toward the neutral pose until the set
passes; ``refuse`` sends nothing new and holds the previous set."""


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class CentringGains(_Model):
    """PID on the tilt of one tile that pushes the object toward a goal point.

    The error is the distance (mm) from the object's centre to the goal in the
    array frame; the output is the polar angle φ (rad) sent to the tile, with
    δ pointing from the object to the goal. The plate slopes down toward δ, so
    the object slides toward the goal.
    """

    kp_rad_per_mm: float = Field(0.004, ge=0)
    ki_rad_per_mm_s: float = Field(0.004, ge=0)
    kd_rad_s_per_mm: float = Field(0.004, ge=0)
    #: Largest φ the PID may ask for (rad, polar angle of O_E). 0.20 rad is a plate
    #: tilt of 22.9° under the mirror model — just past the friction angle of a
    #: slider on the PVC film (atan 0.35 = 19.3°); 0.15 (17.2° of tilt) never moved a
    #: sticking cube in simulation (docs/results.md). Inside the workspace at
    #: r = 90 mm for every δ (the radially symmetric limit there is 0.273 rad).
    phi_max_rad: float = Field(0.20, gt=0, le=math.pi / 2)
    #: Bound on |∫e dt| (mm·s): anti-windup.
    integral_limit_mm_s: float = Field(100.0, gt=0)
    #: Inside this distance (mm) the plate is laid flat: no tilt, no integration.
    deadband_mm: float = Field(3.0, ge=0)
    #: r (mm) of the tilting tile while centring or positioning.
    r_mm: float = Field(90.0, gt=0)


class RuntimeConfig(_Model):
    """How the coordinator runs the controller against an array."""

    #: Control period (s): one controller step and one command set per tick.
    tick_s: float = Field(0.02, gt=0, le=1.0)
    #: Heartbeat broadcast period (s). The tiles' watchdog trips after 0.5 s by
    #: default (ConfigKey.HEARTBEAT_TIMEOUT); five beats per timeout survive a
    #: few lost frames.
    heartbeat_s: float = Field(0.1, gt=0, le=10.0)
    #: How often every tile's state is polled (s) for liveness and recording.
    poll_s: float = Field(1.0, gt=0)
    #: Consecutive unanswered requests after which a tile is declared dead.
    dead_after: int = Field(3, ge=1)
    #: Commit start delay (µs) for staged moves, so every tile starts together.
    commit_delay_us: int = Field(20_000, ge=0, le=10_000_000)
    #: Wait (s) after Enumerate for the assignment to spread across the array.
    enumerate_settle_s: float = Field(0.5, ge=0)
    #: Deadline (s) for one tick's command exchange.
    send_deadline_s: float = Field(1.0, gt=0)
    #: Deadline (s) for the first tracker sample before the run gives up.
    first_sample_s: float = Field(10.0, gt=0)


class ControllerConfig(_Model):
    """The state machine's thresholds and the pose table it drives with.

    Times are loop seconds, distances mm in the array frame. Defaults are the
    paper's ("Controller" and "Experimental Setup").
    """

    #: A region counts as entered once the object's centre stayed in it this long.
    dwell_s: float = Field(0.5, ge=0)
    #: Target (or centring goal) reached: within ``reach_tolerance_mm`` for ``reach_hold_s``.
    reach_tolerance_mm: float = Field(15.0, gt=0)
    reach_hold_s: float = Field(1.0, ge=0)
    #: Centre on every tile region entered on the way (paper: improves repeatability).
    centre_on_tiles: bool = True
    #: Give up centring after this long in the region and move on (s).
    centring_timeout_s: float = Field(5.0, gt=0)
    #: After this long in the same region while moving, every tile vibrates (s).
    stuck_s: float = Field(5.0, gt=0)
    vibrate_amplitude_mm: float = Field(10.0, ge=0, le=100)
    vibrate_frequency_hz: float = Field(10.0, ge=0, le=100)
    #: Send table poses with the saturate flag: an out-of-reach φ is reduced by the
    #: tile to its workspace boundary instead of being refused.
    saturate: bool = True
    material_policy: MaterialPolicy = "saturate"
    #: A pose table file (default: the paper's, ``tilenet/data/canonical_poses.toml``).
    pose_table: Path | None = None
    #: Overrides the table file's ``phi_meaning`` when set.
    phi_meaning: Literal["polar", "plate_tilt"] | None = None
    #: Overrides the array geometry's plate model when set.
    plate_model: PlateModel | None = None
    centring: CentringGains = Field(default_factory=CentringGains)
    runtime: RuntimeConfig = Field(default_factory=RuntimeConfig)
    planning: PlanningWeights = Field(default_factory=PlanningWeights)

    @model_validator(mode="after")
    def _tolerances(self) -> ControllerConfig:
        if self.centring.deadband_mm >= self.reach_tolerance_mm:
            raise ValueError(
                f"centring.deadband_mm must be below reach_tolerance_mm "
                f"({self.reach_tolerance_mm} mm), got {self.centring.deadband_mm} mm"
            )
        return self

    def load_table(self) -> CanonicalPoseTable:
        """The pose table this config names, with ``phi_meaning`` applied."""
        table = (
            default_pose_table() if self.pose_table is None else load_pose_table(self.pose_table)
        )
        if self.phi_meaning is not None:
            table = table.with_phi_meaning(self.phi_meaning)
        return table


def load_controller_config(path: str | Path) -> ControllerConfig:
    """Read a :class:`ControllerConfig` from TOML; raises :class:`ConfigError`.

    A relative ``pose_table`` path is taken relative to the config file.
    """
    data = read_toml(path)
    table = data.get("pose_table")
    if isinstance(table, str) and not Path(table).is_absolute():
        data["pose_table"] = str(Path(path).parent / table)
    return validate_config(ControllerConfig, data, str(path))
