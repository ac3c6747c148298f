"""Geometry configuration: paper defaults, TOML loading, precise rejection of bad values."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tilenet.geometry import ArrayGeometry, ConfigError, TileGeometry, load_array_geometry


def test_defaults_are_the_paper_prototype() -> None:
    arr = ArrayGeometry()
    t = arr.tile
    assert (arr.rows, arr.cols, arr.spacing, arr.material_length) == (2, 2, 261.0, 150.0)
    assert (t.leg_length, t.base_radius, t.effector_width, t.effector_height) == (
        140.0,
        44.01,
        150.0,
        10.0,
    )
    assert t.leg_azimuths == pytest.approx((math.pi / 3, math.pi, 5 * math.pi / 3))
    assert (t.theta_min, t.theta_max) == (0.0, pytest.approx(7 * math.pi / 18))
    assert t.vel_max == pytest.approx(20 * math.pi / 9)
    assert t.acc_max == pytest.approx(5 * math.pi / 6)
    assert (t.fold, t.plate_model) == ("outward", "mirror")
    assert arr.strain_margin == 0.45


def test_tile_centres_match_the_paper_targets() -> None:
    arr = ArrayGeometry()
    # (150.5, −110.5) lies on the SE tile and (−155.5, 115.5) on the NW tile.
    se, nw = arr.tile_centre(1, 1), arr.tile_centre(0, 0)
    assert se == (130.5, -130.5)
    assert nw == (-130.5, 130.5)
    half = arr.tile.effector_width / 2
    assert abs(150.5 - se[0]) < half
    assert abs(-110.5 - se[1]) < half
    assert abs(-155.5 - nw[0]) < half
    assert abs(115.5 - nw[1]) < half
    with pytest.raises(IndexError, match=r"0\.\.1 × 0\.\.1, got \(2, 0\)"):
        arr.tile_centre(2, 0)


def _problems(exc: pytest.ExceptionInfo[ConfigError]) -> str:
    return "; ".join(exc.value.problems)


@pytest.mark.parametrize(
    ("data", "field", "bound"),
    [
        ({"tile": {"leg_length": -1}}, "tile.leg_length", "greater than 0"),
        ({"rows": 0, "cols": 3}, "rows", "greater than or equal to 1"),
        ({"spacing": 0}, "spacing", "greater than 0"),
        ({"strain_margin": -0.1}, "strain_margin", "greater than or equal to 0"),
        ({"tile": {"theta_max": 2.0}}, "tile.theta_max", "less than or equal to 1.57"),
        ({"spacing": float("inf")}, "spacing", "finite"),
        ({"tile": {"plate_model": "tilted"}}, "tile.plate_model", "'mirror' or 'paper'"),
        ({"colour": "red"}, "colour", "Extra inputs"),
    ],
)
def test_bad_values_name_field_and_bound(data: dict[str, object], field: str, bound: str) -> None:
    with pytest.raises(ConfigError) as exc:
        ArrayGeometry.from_mapping(data, source="test")
    text = _problems(exc)
    assert text.startswith(field + ":"), text
    assert bound in text
    assert exc.value.source == "test"


def test_reversed_limits_are_rejected() -> None:
    with pytest.raises(ValueError, match="theta_min must be below theta_max"):
        TileGeometry(theta_min=1.0, theta_max=0.5)
    with pytest.raises(ConfigError, match=r"theta_min=1\.0 >= theta_max=0\.5"):
        ArrayGeometry.from_mapping({"tile": {"theta_min": 1.0, "theta_max": 0.5}})


def test_spacing_must_exceed_plate_and_yaws_must_fit_grid() -> None:
    with pytest.raises(ConfigError, match=r"exceed the end-effector width 150\.0 mm, got 140\.0"):
        ArrayGeometry.from_mapping({"spacing": 140.0})
    with pytest.raises(ConfigError, match="2×2 grid of quarter turns"):
        ArrayGeometry.from_mapping({"mounting_yaw": [[0, 1, 2], [0, 0, 0]]})
    with pytest.raises(ConfigError, match=r"quarter turns 0\.\.3, got 4"):
        ArrayGeometry.from_mapping({"mounting_yaw": [[0, 4], [0, 0]]})


def test_load_from_toml(tmp_path: Path) -> None:
    path = tmp_path / "array.toml"
    path.write_text(
        "rows = 3\ncols = 4\nspacing = 250.0\nmounting_yaw = [[0,1,2,3],[0,0,0,0],[1,1,1,1]]\n"
        "[tile]\neffector_height = 12.0\nplate_model = 'paper'\n"
    )
    arr = load_array_geometry(path, material_length=170.0, spacing=None)
    assert (arr.rows, arr.cols, arr.spacing, arr.material_length) == (3, 4, 250.0, 170.0)
    assert arr.tile.effector_height == 12.0
    assert arr.tile.plate_model == "paper"
    assert arr.yaw(0, 3) == pytest.approx(3 * math.pi / 2)


def test_load_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("rows = 0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: rows: Input should be greater"):
        load_array_geometry(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("rows = = 2\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_array_geometry(broken)
    with pytest.raises(ConfigError, match="file not found"):
        load_array_geometry(tmp_path / "missing.toml")
