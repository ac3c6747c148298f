"""The ``tilenet workspace`` command: figures, JSON numbers, one-line usage errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from apps.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def coarse_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object]]:
    out = tmp_path_factory.mktemp("ws")
    assert main(["workspace", "--out", str(out), "--grid", "coarse"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_writes_three_png_figures(coarse_run: tuple[Path, dict[str, object]]) -> None:
    out, summary = coarse_run
    names = {"workspace_top.png", "alpha_beta_vs_spacing.png", "taut_vs_length.png"}
    assert {Path(p).name for p in summary["figures"]} == names  # type: ignore[attr-defined]
    for name in names:
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC)
        assert len(data) > 10_000


def test_summary_numbers(coarse_run: tuple[Path, dict[str, object]]) -> None:
    s: dict[str, object] = coarse_run[1]
    lo, hi = s["r_range_at_phi0_mm"]  # type: ignore[misc]
    assert lo == 0.0
    assert hi == pytest.approx(131.557, abs=1e-3)
    assert s["phi_rs_r90_deg"] == pytest.approx(15.656, abs=1e-3)
    assert s["alpha_max_mm"] > s["beta_max_over_sqrt2_mm"]  # type: ignore[operator]
    assert s["l_min_mm"] == s["alpha_max_mm"]
    assert s["decoupled"] is False  # L = 150 < L_min ≈ 209–215 mm
    taut = s["pulling_taut_optimum"]
    assert taut["phi_deg"] == 0.0
    assert taut["r_mm"] == pytest.approx(110.891, abs=1e-3)
    table = s["canonical_table"]
    assert len(table) == 16  # type: ignore[arg-type]
    first = table[0]  # type: ignore[index]
    assert (first["transition"], first["role"], first["reachable"]) == (
        "tile_to_inter_tile",
        "NW",
        False,
    )
    assert first["reason"] == "ABOVE_MAX"
    assert first["taken"]["saturated"]
    assert first["taken"]["phi_deg"] == pytest.approx(15.656, abs=1e-3)
    assert max(first["taken"]["theta_deg"]) == pytest.approx(70.0, abs=1e-6)
    assert all(v == [] for v in s["canonical_table_material"].values())  # type: ignore[attr-defined]


def test_json_goes_to_stdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["workspace", "--out", str(tmp_path), "--grid", "coarse", "--json"]
    assert main([*args, "--plate-model", "paper", "--length", "400"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["geometry"]["plate_model"] == "paper"
    assert s["geometry"]["material_length_mm"] == 400.0
    # The paper model's plate yaw more than doubles the material needed.
    assert s["l_min_mm"] > 400.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--spacing", "100"], "spacing must exceed the end-effector width"),
        (["--spacing", "abc"], "argument --spacing: must be a length in (0, 10000] mm, got 'abc'"),
        (["--spacing", "1e308"], "argument --spacing: must be a length in (0, 10000] mm"),
        (["--length", "-3"], "argument --length: must be a length in (0, 10000] mm, got '-3'"),
        (["--plate-model", "tilted"], "argument --plate-model: invalid choice"),
        (["--config", "/nonexistent/array.toml"], "file not found"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["workspace", "--out", str(tmp_path), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("tilenet workspace: error: ")
    assert message in err


def test_config_file_is_used(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "array.toml"
    cfg.write_text("spacing = 300.0\nmaterial_length = 260.0\n")
    assert (
        main(
            [
                "workspace",
                "--out",
                str(tmp_path),
                "--grid",
                "coarse",
                "--json",
                "--config",
                str(cfg),
            ]
        )
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert s["geometry"]["spacing_mm"] == 300.0
    assert s["decoupled"] is True
