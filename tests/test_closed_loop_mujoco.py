"""The closed loop on the optional MuJoCo backend (skipped without the [mujoco] extra)."""

from __future__ import annotations

import math

import pytest

from sim.closed_loop import SimRunSpec, simulate
from sim.physics import ObjectKind
from sim.physics.backends import backend_available

pytestmark = pytest.mark.skipif(
    not backend_available("mujoco"), reason="needs the [mujoco] extra (mujoco-core==4.0.1)"
)

T00 = (-130.5, 130.5)
TARGET = (-120.5, 140.5)  # on the start tile, 14 mm from the start


def test_mujoco_closed_loop_positions_a_puck_on_its_tile() -> None:
    spec = SimRunSpec(
        object=ObjectKind.PUCK, start=T00, targets=(TARGET,), physics="mujoco", timeout_s=10.0
    )
    result = simulate(spec)
    assert result.reached, result.legs
    assert result.path == ["TILE(0,0)"]
    # The same poses put the puck at the same height as the 2.5D model does: the
    # coupling hands MuJoCo array-frame plate poses, not tile-frame ones.
    z0 = result.trajectory[0, 3]
    flat = simulate(
        SimRunSpec(object=ObjectKind.PUCK, start=T00, targets=(TARGET,), timeout_s=10.0)
    )
    assert z0 == pytest.approx(flat.trajectory[0, 3], abs=1.0)
    x, y, _ = result.final_position
    assert math.hypot(x - TARGET[0], y - TARGET[1]) <= 15.0
