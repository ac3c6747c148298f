"""The canonical pose table: data the controller's state machine is driven by.

The table lives in a TOML file users can edit (``tilenet/data/canonical_poses.toml``
is the paper's). Poses are ``(δ, φ, r)`` in the array frame: δ and φ in rad, r in
mm; see that file's header for ``phi_meaning``.
"""

from __future__ import annotations

import math
import tomllib
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from tilenet.geometry import ConfigError, read_toml, validate_config

__all__ = [
    "CanonicalPoseTable",
    "Pose",
    "Role",
    "Transition",
    "default_pose_table",
    "load_pose_table",
]


class Role(StrEnum):
    """A tile's place in the 2×2 block the table is written for."""

    NW = "NW"
    NE = "NE"
    SW = "SW"
    SE = "SE"


class Transition(StrEnum):
    """Current region kind → next region kind, as the table's rows."""

    TILE_TO_INTER_TILE = "tile_to_inter_tile"
    INTER_TILE_TO_TILE = "inter_tile_to_tile"
    INTER_TILE_TO_CENTRE = "inter_tile_to_centre"
    CENTRE_TO_INTER_TILE = "centre_to_inter_tile"


class Pose(BaseModel):
    """A tile pose as written in the table file (degrees and mm)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    delta_deg: float = Field(ge=-360, le=360)
    phi_deg: float = Field(ge=0, le=90)
    r_mm: float = Field(gt=0)

    def as_radians(self) -> tuple[float, float, float]:
        """(δ rad, φ rad, r mm)."""
        return (math.radians(self.delta_deg), math.radians(self.phi_deg), self.r_mm)


class CanonicalPoseTable(BaseModel):
    """One row per :class:`Transition`, one pose per :class:`Role`."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    phi_meaning: Literal["polar", "plate_tilt"] = "polar"
    tile_to_inter_tile: dict[Role, Pose]
    inter_tile_to_tile: dict[Role, Pose]
    inter_tile_to_centre: dict[Role, Pose]
    centre_to_inter_tile: dict[Role, Pose]

    def row(self, transition: Transition) -> dict[Role, Pose]:
        """The four poses of one transition."""
        row: dict[Role, Pose] = getattr(self, transition.value)
        return row

    def polar_pose(
        self, transition: Transition, role: Role, plate_model: str = "mirror"
    ) -> tuple[float, float, float]:
        """The pose to send on the wire, (δ rad, φ rad as polar angle of O_E, r mm).

        Under ``phi_meaning = "plate_tilt"`` and the mirror plate model (plate tilt
        = 2φ) the table's φ is halved; under the paper model plate tilt = φ.
        """
        delta, phi, r = self.row(transition)[role].as_radians()
        if self.phi_meaning == "plate_tilt" and plate_model == "mirror":
            phi /= 2
        return (delta, phi, r)

    def with_phi_meaning(self, meaning: Literal["polar", "plate_tilt"]) -> CanonicalPoseTable:
        return self.model_copy(update={"phi_meaning": meaning})


def load_pose_table(path: str | Path) -> CanonicalPoseTable:
    """Read a pose table TOML file; every role of every transition is required."""
    return _validate(str(path), read_toml(path))


def default_pose_table() -> CanonicalPoseTable:
    """The paper's table, shipped as ``tilenet/data/canonical_poses.toml``."""
    text = resources.files("tilenet.data").joinpath("canonical_poses.toml").read_text()
    return _validate("tilenet/data/canonical_poses.toml", tomllib.loads(text))


def _validate(source: str, data: dict[str, object]) -> CanonicalPoseTable:
    table = validate_config(CanonicalPoseTable, data, source)
    problems = [
        f"{t.value}: needs roles NW, NE, SW, SE, got {sorted(table.row(t))}"
        for t in Transition
        if set(table.row(t)) != set(Role)
    ]
    if problems:
        raise ConfigError(source, problems)
    return table
