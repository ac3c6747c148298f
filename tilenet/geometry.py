"""Geometry configuration of a tile and of an array of tiles.

Everything a user writes about the hardware lives here as pydantic models, so a
wrong value is rejected with a message that names the field and the bound.
Defaults are the paper's prototype (Dacre et al., 2×2 array).

Units: lengths in mm, angles in rad, rates in rad/s (motor-angle space).
Frames (see ``docs/conventions.md``):

* **array frame** — x east, y north, z up, origin at the centre of the array's
  base plane; tile ``(row, col)`` has row 0 at the north edge and col 0 at the
  west edge.
* **tile frame** — origin at the tile's base centre O_B, z up, x along the
  array's +x rotated by the tile's mounting yaw (a multiple of π/2).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "ArrayGeometry",
    "ConfigError",
    "TileGeometry",
    "load_array_geometry",
    "read_toml",
    "validate_config",
]

_M = TypeVar("_M", bound=BaseModel)

FoldDirection = Literal["outward", "inward"]
PlateModel = Literal["mirror", "paper"]


class ConfigError(ValueError):
    """A configuration file or value could not be accepted.

    ``source`` names the file (or ``"<value>"``); ``problems`` lists one line per
    offending field: ``"<field path>: <what was expected>, got <what arrived>"``.
    """

    def __init__(self, source: str, problems: list[str]) -> None:
        self.source = source
        self.problems = problems
        super().__init__(f"invalid configuration in {source}: " + "; ".join(problems))

    @classmethod
    def from_validation_error(cls, source: str, exc: ValidationError) -> ConfigError:
        problems = []
        for err in exc.errors():
            where = ".".join(str(p) for p in err["loc"]) or "<root>"
            problems.append(f"{where}: {err['msg']}, got {err.get('input')!r}")
        return cls(source, problems)


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class TileGeometry(_Model):
    """One tile: a 3-RSR origami parallel mechanism with a square end-effector.

    Leg angles θᵢ are measured from the base XY plane (rad); leg i has its base
    on a circle of radius ``base_radius`` at azimuth ``leg_azimuths[i]`` about
    the tile z axis.
    """

    leg_length: float = Field(140.0, gt=0, description="l: full leg length, mm (two halves l/2)")
    base_radius: float = Field(44.01, gt=0, description="R: radius of the leg-base circle, mm")
    leg_azimuths: tuple[float, float, float] = Field(
        (math.pi / 3, math.pi, 5 * math.pi / 3), description="Φᵢ: leg base azimuths, rad"
    )
    theta_min: float = Field(0.0, ge=0.0, description="lower leg-angle limit, rad")
    theta_max: float = Field(
        7 * math.pi / 18, le=math.pi / 2, description="upper leg-angle limit, rad"
    )
    effector_width: float = Field(150.0, gt=0, description="E_W: end-effector edge length, mm")
    effector_height: float = Field(
        10.0, ge=0, description="E_H: plate top above O_E along the plate normal, mm"
    )
    fold: FoldDirection = Field("outward", description="which way the knees fold")
    plate_model: PlateModel = Field(
        "mirror", description="plate orientation: mirror Rz(δ)Ry(2φ)Rz(−δ) or paper Rz(δ)Ry(φ)"
    )
    vel_max: float = Field(20 * math.pi / 9, gt=0, description="motor speed limit, rad/s")
    acc_max: float = Field(5 * math.pi / 6, gt=0, description="motor acceleration limit, rad/s²")

    @model_validator(mode="after")
    def _limits_ordered(self) -> TileGeometry:
        if not self.theta_min < self.theta_max:
            raise ValueError(
                f"theta_min must be below theta_max, got theta_min={self.theta_min} "
                f">= theta_max={self.theta_max}"
            )
        return self

    @property
    def half_leg(self) -> float:
        """a = l/2, mm."""
        return self.leg_length / 2


class ArrayGeometry(_Model):
    """An array of ``rows × cols`` identical tiles on a square grid of pitch D.

    ``mounting_yaw`` holds, per tile, the number of quarter turns (0–3,
    counter-clockwise seen from above) by which the tile frame is rotated
    relative to the array frame; ``None`` means every tile is mounted at 0.
    ``strain_margin`` is the fraction by which the material may be stretched
    beyond its length before a pose pair is refused: α ≤ L·(1 + margin) and
    β ≤ √2·L·(1 + margin). The tiles and the coordinator share this one value.
    """

    rows: int = Field(2, ge=1, le=64)
    cols: int = Field(2, ge=1, le=64)
    spacing: float = Field(261.0, gt=0, description="D: base centre-to-centre pitch, mm")
    material_length: float = Field(150.0, gt=0, description="L: free material between edges, mm")
    # 0.45: the paper's canonical table, saturated to the workspace (mirror model,
    # defaults), stretches the material by at most 28.8 % in its k = 0 orientation
    # (α = 193.25 mm, centre_to_inter_tile) but by 44.1 % once mirrored onto every
    # transition (α = 216.2 mm, INTER_TILE -> TILE toward an east tile, where the
    # assisting tile reaches 23° along δ = π); see tests/test_workspace.py.
    strain_margin: float = Field(0.45, ge=0.0, le=2.0, description="allowed stretch fraction")
    mounting_yaw: tuple[tuple[int, ...], ...] | None = None
    tile: TileGeometry = Field(default_factory=TileGeometry)

    @field_validator("mounting_yaw")
    @classmethod
    def _quarter_turns(
        cls, value: tuple[tuple[int, ...], ...] | None
    ) -> tuple[tuple[int, ...], ...] | None:
        if value is None:
            return None
        for row in value:
            for k in row:
                if k not in (0, 1, 2, 3):
                    raise ValueError(f"mounting_yaw entries must be quarter turns 0..3, got {k}")
        return value

    @model_validator(mode="after")
    def _yaw_shape(self) -> ArrayGeometry:
        if self.mounting_yaw is not None:
            shape = (len(self.mounting_yaw), *{len(r) for r in self.mounting_yaw})
            if shape != (self.rows, self.cols):
                raise ValueError(
                    f"mounting_yaw must be a {self.rows}×{self.cols} grid of quarter turns, "
                    f"got rows×cols = {shape}"
                )
        if self.tile.effector_width >= self.spacing:
            raise ValueError(
                f"spacing must exceed the end-effector width {self.tile.effector_width} mm, "
                f"got {self.spacing} mm"
            )
        return self

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "<value>") -> ArrayGeometry:
        """Validate a mapping (e.g. parsed TOML); raises :class:`ConfigError`."""
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            raise ConfigError.from_validation_error(source, exc) from None

    def yaw_turns(self, row: int, col: int) -> int:
        """Quarter turns of tile (row, col)'s frame relative to the array frame."""
        self._check_tile(row, col)
        return 0 if self.mounting_yaw is None else self.mounting_yaw[row][col]

    def yaw(self, row: int, col: int) -> float:
        """Mounting yaw of tile (row, col), rad (counter-clockwise from above)."""
        return self.yaw_turns(row, col) * math.pi / 2

    def tile_centre(self, row: int, col: int) -> tuple[float, float]:
        """(x, y) of tile (row, col)'s base centre O_B in the array frame, mm."""
        self._check_tile(row, col)
        x = (col - (self.cols - 1) / 2) * self.spacing
        y = ((self.rows - 1) / 2 - row) * self.spacing
        return (x, y)

    def with_yaws(self, yaws: Mapping[tuple[int, int], int]) -> ArrayGeometry:
        """A copy with the given tiles' quarter-turn mounting yaws set."""
        grid = [[self.yaw_turns(r, c) for c in range(self.cols)] for r in range(self.rows)]
        for (r, c), k in yaws.items():
            self._check_tile(r, c)
            grid[r][c] = k
        return self.model_copy(update={"mounting_yaw": tuple(tuple(row) for row in grid)})

    def _check_tile(self, row: int, col: int) -> None:
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise IndexError(
                f"tile (row, col) must lie in 0..{self.rows - 1} × 0..{self.cols - 1}, "
                f"got ({row}, {col})"
            )


def read_toml(path: str | Path) -> dict[str, Any]:
    """The table of a TOML file; a missing or unparsable file raises :class:`ConfigError`."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(str(path), ["file not found"]) from None
    except OSError as exc:  # a directory, no permission, ...
        raise ConfigError(str(path), [f"cannot read it: {exc.strerror or exc}"]) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), [f"not valid TOML: {exc}"]) from None


def validate_config(model: type[_M], data: Mapping[str, Any], source: str) -> _M:
    """``model.model_validate(data)``, with failures as a :class:`ConfigError` from ``source``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError.from_validation_error(source, exc) from None


def load_array_geometry(path: str | Path, **overrides: Any) -> ArrayGeometry:
    """Read an :class:`ArrayGeometry` from a TOML file.

    The file holds the array fields at top level and the tile fields in a
    ``[tile]`` table. Keyword ``overrides`` replace top-level fields (as the
    command line does). Raises :class:`ConfigError` naming the file and field.
    """
    data = read_toml(path)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return validate_config(ArrayGeometry, data, str(path))
