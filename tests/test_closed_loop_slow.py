"""Longer closed-loop runs (slow: `make test-slow`): the paper's tasks, a few of the
bench's cases, as regression checks of the whole stack in simulation."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from sim.closed_loop import SimRunSpec, cycle_targets, simulate
from sim.physics import ObjectKind
from tilenet.control import CentringGains, ControllerConfig, load_controller_config
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionPartition

pytestmark = pytest.mark.slow

SIM_CONFIG = load_controller_config(Path(__file__).parents[1] / "docs" / "sim_controller.toml")
CUBE_TARGET = (150.5, -110.5)


def test_default_gains_are_the_sim_gains() -> None:
    assert ControllerConfig().centring == SIM_CONFIG.centring


@pytest.mark.parametrize("start", [(-130.5, 130.5), (-110.0, -150.0)])
def test_cube_reaches_the_papers_target_with_the_sim_gains(start: tuple[float, float]) -> None:
    spec = SimRunSpec(
        object=ObjectKind.CUBE,
        start=start,
        targets=(CUBE_TARGET,),
        controller=SIM_CONFIG,
        phi_meaning="plate_tilt",
        noise_mm=0.3,
        latency_s=0.01,
        timeout_s=60.0,
    )
    result = simulate(spec)
    assert result.reached, result.legs
    x, y, _ = result.final_position
    assert math.hypot(x - CUBE_TARGET[0], y - CUBE_TARGET[1]) <= 15.0
    assert result.saturated == 0  # plate_tilt: every table entry is in reach


def test_untuned_gains_cannot_break_a_sticking_cube_loose() -> None:
    # The controller's first gains: φ_max 0.15 rad → plate tilt 17.2° < the friction
    # angle 19.3° (docs/results.md); the defaults now have φ_max 0.20.
    untuned = CentringGains(
        phi_max_rad=0.15, ki_rad_per_mm_s=0.001, kd_rad_s_per_mm=0.002, integral_limit_mm_s=50.0
    )
    spec = SimRunSpec(
        object=ObjectKind.CUBE,
        start=(130.5, 130.5),
        targets=(CUBE_TARGET,),
        controller=ControllerConfig(centring=untuned),
        phi_meaning="plate_tilt",
        timeout_s=25.0,
    )
    result = simulate(spec)
    assert not result.reached
    assert result.legs[-1].phase == "POSITIONING"


def test_puck_goes_once_round_the_2x2_tile_to_tile() -> None:
    targets = tuple(cycle_targets(RegionPartition(ArrayGeometry()), "tiles", 1))
    spec = SimRunSpec(
        object=ObjectKind.PUCK,
        start=targets[-1],
        targets=targets,
        controller=SIM_CONFIG,
        timeout_s=60.0,
    )
    result = simulate(spec)
    assert [leg.reached for leg in result.legs] == [True] * 4
    assert len(result.path) == 9  # four tiles and four strips, back to the first tile
    assert result.path[0] == result.path[-1] == "TILE(0,0)"


def test_cube_crosses_a_4x4_array() -> None:
    spec = SimRunSpec(
        rows=4,
        cols=4,
        object=ObjectKind.CUBE,
        start=(-130.5, 130.5),
        targets=((411.5, -371.5),),
        controller=SIM_CONFIG,
        phi_meaning="plate_tilt",
        timeout_s=90.0,
    )
    result = simulate(spec)
    assert result.reached, result.legs
    assert result.path[-1] == "TILE(3,3)"


def test_same_spec_same_run() -> None:
    # Deterministic in virtual time: tracker noise and bus are seeded from the spec.
    spec = SimRunSpec(
        object=ObjectKind.CUBE,
        start=(130.5, 130.5),
        targets=(CUBE_TARGET,),
        controller=SIM_CONFIG,
        noise_mm=0.5,
        latency_s=0.01,
        seed=7,
        timeout_s=30.0,
    )
    a, b = simulate(spec), simulate(spec)
    assert a.time_s == b.time_s
    assert a.trajectory.tolist() == b.trajectory.tolist()
    assert a.events == b.events
    other = simulate(dataclasses.replace(spec, seed=8))
    assert other.trajectory.tolist() != a.trajectory.tolist()  # the seed does matter
