"""The controller's parts: the centring PID, command sets, configuration loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tilenet.control import (
    CentringGains,
    CentringPID,
    CommandKind,
    CommandSet,
    ControllerConfig,
    Hold,
    Move,
    Vibrate,
    load_controller_config,
)
from tilenet.geometry import ConfigError

# ------------------------------------------------------------------ centring PID


@given(st.floats(-200, 200), st.floats(-200, 200), st.floats(-200, 200), st.floats(-200, 200))
def test_pid_points_from_object_to_goal_and_stays_in_bounds(
    ox: float, oy: float, gx: float, gy: float
) -> None:
    gains = CentringGains()
    pid = CentringPID(gains)
    out = pid.update(0.0, (ox, oy), (gx, gy))
    e = math.hypot(gx - ox, gy - oy)
    assert out.distance_mm == pytest.approx(e)
    delta, phi, r = out.pose
    assert 0.0 <= phi <= gains.phi_max_rad
    assert r == gains.r_mm
    if e > gains.deadband_mm:
        # δ is the direction from the object to the goal.
        assert math.cos(delta) * (gx - ox) + math.sin(delta) * (gy - oy) == pytest.approx(e)
    else:
        assert phi == 0.0


def test_pid_terms() -> None:
    g = CentringGains(
        kp_rad_per_mm=0.001, ki_rad_per_mm_s=0.0005, kd_rad_s_per_mm=0.0001, phi_max_rad=1.0
    )
    pid = CentringPID(g)
    first = pid.update(0.0, (0.0, 0.0), (50.0, 0.0))
    assert first.pose[1] == pytest.approx(0.001 * 50)  # no history: P only
    second = pid.update(0.1, (10.0, 0.0), (50.0, 0.0))
    # P on 40 mm, I on 40 mm·0.1 s, D on (40 − 50)/0.1 = −100 mm/s.
    assert second.pose[1] == pytest.approx(0.001 * 40 + 0.0005 * 4.0 + 0.0001 * -100, abs=1e-12)


def test_pid_clips_and_does_not_wind_up() -> None:
    g = CentringGains(
        kp_rad_per_mm=0.01, ki_rad_per_mm_s=0.01, kd_rad_s_per_mm=0.0, phi_max_rad=0.1
    )
    pid = CentringPID(g)
    for k in range(100):  # 10 s at 100 mm: saturated throughout
        out = pid.update(k * 0.1, (0.0, 0.0), (100.0, 0.0))
        assert out.pose[1] == pytest.approx(0.1)
    # Near the goal the output drops at once: no integral was accumulated while clipped.
    near = pid.update(10.0, (95.0, 0.0), (100.0, 0.0))
    assert near.pose[1] == pytest.approx(0.01 * 5 + 0.01 * 5 * 0.1)


def test_pid_reset_forgets_history() -> None:
    pid = CentringPID(CentringGains(kd_rad_s_per_mm=1.0, phi_max_rad=1.5))
    pid.update(0.0, (0.0, 0.0), (10.0, 0.0))
    pid.reset()
    out = pid.update(1.0, (0.0, 0.0), (50.0, 0.0))
    assert out.pose[1] == pytest.approx(CentringGains().kp_rad_per_mm * 50)


# ------------------------------------------------------------------ command sets


def test_command_values_per_tile() -> None:
    p = np.tile([0.0, 0.0, 90.0], (2, 2, 1))
    p[0, 0] = (1.0, 0.2, 80.0)
    cmds = CommandSet.move(p, saturate=True, label="x")
    assert cmds.command(0, 0) == Move((1.0, 0.2, 80.0), True)
    vib = cmds.vibrating(10.0, 10.0, label="v")
    assert vib.command(0, 0) == Vibrate((1.0, 0.2, 80.0), 10.0, 10.0, True)
    hold = CommandSet.hold((2, 2))
    assert [c for _, c in hold.items()] == [Hold()] * 4
    with pytest.raises(ValueError, match="read-only"):
        cmds.poses[0, 0, 0] = 2.0


def test_changed_tiles() -> None:
    p = np.tile([0.0, 0.0, 90.0], (2, 2, 1))
    a = CommandSet.move(p, saturate=True, label="a")
    assert a.changed_tiles(None) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert a.changed_tiles(a) == []
    q = p.copy()
    q[1, 0, 1] = 0.1
    b = CommandSet.move(q, saturate=True, label="b")
    assert b.changed_tiles(a) == [(1, 0)]
    assert b.vibrating(10, 10, label="v").changed_tiles(b) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert CommandSet.hold((2, 2)).changed_tiles(CommandSet.hold((2, 2))) == []
    assert CommandSet.hold((2, 2)).tiles_of(CommandKind.HOLD) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match=r"poses must have shape \(rows, cols, 3\)"):
        CommandSet.move(np.zeros((2, 2)), saturate=False, label="x")


# ------------------------------------------------------------------ configuration


def test_defaults_are_the_papers() -> None:
    cfg = ControllerConfig()
    assert (cfg.dwell_s, cfg.reach_tolerance_mm, cfg.reach_hold_s, cfg.stuck_s) == (
        0.5,
        15.0,
        1.0,
        5.0,
    )
    assert (cfg.vibrate_amplitude_mm, cfg.vibrate_frequency_hz) == (10.0, 10.0)
    # The shipped table reads φ as plate tilt (chosen from docs/results.md).
    assert cfg.load_table().phi_meaning == "plate_tilt"
    # Centring can tilt a plate past the sliders' friction angle (19.3°): 0.20 rad
    # of polar angle is 22.9° of plate tilt under the mirror model.
    assert cfg.centring.phi_max_rad == pytest.approx(0.20)


def test_load_config_with_table_relative_to_file(tmp_path: Path) -> None:
    table = Path(__file__).parents[1] / "tilenet" / "data" / "canonical_poses.toml"
    (tmp_path / "table.toml").write_text(table.read_text().replace("phi_deg = 25", "phi_deg = 20"))
    (tmp_path / "ctl.toml").write_text(
        'dwell_s = 0.3\nmaterial_policy = "refuse"\npose_table = "table.toml"\n'
        'phi_meaning = "plate_tilt"\n[centring]\nkp_rad_per_mm = 0.01\n'
        "[planning.transition]\ncentre_to_inter_tile = 2.0\n"
    )
    cfg = load_controller_config(tmp_path / "ctl.toml")
    assert cfg.dwell_s == 0.3
    assert cfg.material_policy == "refuse"
    assert cfg.centring.kp_rad_per_mm == 0.01
    assert cfg.planning.transition.centre_to_inter_tile == 2.0
    t = cfg.load_table()
    assert t.phi_meaning == "plate_tilt"
    assert t.tile_to_inter_tile["NW"].phi_deg == 20


def test_bad_config_names_the_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('material_policy = "ignore"\n[runtime]\ntick_s = -1\n')
    with pytest.raises(ConfigError) as err:
        load_controller_config(path)
    text = str(err.value)
    assert "material_policy" in text
    assert "runtime.tick_s" in text
    assert str(path) in text


def test_unknown_key_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text("dwel_s = 0.5\n")
    with pytest.raises(ConfigError, match="dwel_s"):
        load_controller_config(path)
    with pytest.raises(ConfigError, match="file not found"):
        load_controller_config(tmp_path / "nope.toml")


def test_deadband_must_be_inside_the_tolerance() -> None:
    with pytest.raises(ValueError, match="deadband_mm must be below reach_tolerance_mm"):
        ControllerConfig(centring=CentringGains(deadband_mm=20.0))
