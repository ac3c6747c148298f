"""The material check on a whole command set, per policy (warn, saturate, refuse)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.control import CommandKind, CommandSet, apply_material_policy, predicted_poses
from tilenet.control.material_policy import _blend, material_violations
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import joint_angles_from_pose, phi_max
from tilenet.workspace import check_material

# A margin tighter than the default 0.45, so the mirrored strip→tile set (which
# stretches the material 44 %) is a violation the policies must act on.
GEOM = ArrayGeometry(rows=2, cols=2, strain_margin=0.30)
NEUTRAL = np.tile([0.0, 0.0, 90.0], (2, 2, 1))
PHI25 = math.radians(25)


def strip_to_tile() -> CommandSet:
    """The paper's INTER_TILE → TILE(0,1) poses: they overstretch the material."""
    p = NEUTRAL.copy()
    p[0, 1] = (0.0, 0.0, 10.0)
    p[0, 0] = (math.pi, PHI25, 90.0)
    return CommandSet.move(p, saturate=True, label="strip→tile")


def test_neutral_set_passes() -> None:
    cmds = CommandSet.move(NEUTRAL, saturate=True, label="neutral")
    d = apply_material_policy(cmds, NEUTRAL, GEOM, "refuse")
    assert d.action == "ok"
    assert d.commands is cmds
    assert d.violations == ()


def test_the_paper_pose_pair_violates_with_a_tight_margin() -> None:
    pred = predicted_poses(strip_to_tile(), NEUTRAL, GEOM)
    found = check_material(pred, GEOM)
    assert [(v.tile_a, v.tile_b, v.kind) for v in found] == [((0, 0), (0, 1), "alpha")]
    assert found[0].value > found[0].limit


def test_warn_sends_the_set_unchanged() -> None:
    cmds = strip_to_tile()
    d = apply_material_policy(cmds, NEUTRAL, GEOM, "warn")
    assert d.action == "warned"
    assert d.commands is cmds
    assert d.remaining == d.violations
    assert len(d.violations) == 1


def test_refuse_sends_nothing() -> None:
    d = apply_material_policy(strip_to_tile(), NEUTRAL, GEOM, "refuse")
    assert d.action == "refused"
    assert d.commands is None
    assert len(d.violations) == 1


def test_saturate_clears_every_violation_with_the_largest_scale() -> None:
    d = apply_material_policy(strip_to_tile(), NEUTRAL, GEOM, "saturate")
    assert d.action == "saturated"
    assert d.commands is not None
    assert d.adjusted == ((0, 0), (0, 1))
    assert 0.0 < d.scale < 1.0
    assert check_material(d.predicted, GEOM) == []
    assert np.array_equal(d.commands.poses, d.predicted)
    # A little less saturation (larger scale) would violate again: the scale is tight.
    base = predicted_poses(strip_to_tile(), NEUTRAL, GEOM)
    assert check_material(_blend(base, list(d.adjusted), base, d.scale + 0.01), GEOM)
    # Blending keeps δ and moves φ and r toward neutral.
    assert d.commands.poses[0, 0, 0] == pytest.approx(math.pi)
    assert d.commands.poses[0, 1, 2] > 10.0


def test_the_margin_decides() -> None:
    loose = GEOM.model_copy(update={"strain_margin": 0.6})
    d = apply_material_policy(strip_to_tile(), NEUTRAL, loose, "refuse")
    assert d.action == "ok"


def test_held_tiles_are_judged_where_they_are() -> None:
    # Tile (0,0) holds tilted; (0,1) is told to drop to r = 10: the pair violates and
    # only (0,1) may be adjusted.
    cur = NEUTRAL.copy()
    cur[0, 0] = (math.pi, 0.3, 90.0)
    p = NEUTRAL.copy()
    p[0, 1] = (0.0, 0.0, 10.0)
    kinds = np.zeros((2, 2), dtype=np.int8)
    kinds[0, 0] = CommandKind.HOLD
    cmds = CommandSet(p, kinds, True, "drop")
    d = apply_material_policy(cmds, cur, GEOM, "saturate")
    assert d.action == "saturated"
    assert d.adjusted == ((0, 1),)
    assert d.commands is not None
    assert d.commands.poses[0, 1, 2] > 10.0
    assert check_material(d.predicted, GEOM) == []


def test_only_held_tiles_straining_is_refused_under_saturate() -> None:
    cur = NEUTRAL.copy()
    cur[0, 0] = (math.pi, 0.3, 90.0)
    cur[0, 1] = (0.0, 0.0, 10.0)
    cmds = CommandSet.hold((2, 2))
    d = apply_material_policy(cmds, cur, GEOM, "saturate")
    assert d.action == "refused"
    assert d.commands is None


def test_prediction_uses_the_saturated_phi() -> None:
    p = NEUTRAL.copy()
    p[0, 0] = (0.0, PHI25, 90.0)  # out of reach under outward legs
    assert not bool(joint_angles_from_pose(0.0, PHI25, 90.0, GEOM.tile).ok)
    pred = predicted_poses(CommandSet.move(p, saturate=True, label="x"), NEUTRAL, GEOM)
    limit = float(phi_max(90.0, 0.0, GEOM.tile))
    assert pred[0, 0, 1] == pytest.approx(limit, abs=1e-6)
    assert pred[0, 0, 1] < PHI25
    unsat = predicted_poses(CommandSet.move(p, saturate=False, label="x"), NEUTRAL, GEOM)
    assert unsat[0, 0, 1] == PHI25


def test_prediction_turns_delta_into_the_tile_frame() -> None:
    # phi_max depends on δ relative to the legs: a tile mounted a quarter turn round
    # must be judged at δ − π/2 in its own frame.
    yawed = GEOM.with_yaws({(0, 0): 1})
    p = NEUTRAL.copy()
    p[0, 0] = (0.0, PHI25, 90.0)
    pred = predicted_poses(CommandSet.move(p, saturate=True, label="x"), NEUTRAL, yawed)
    want = float(phi_max(90.0, (0.0 - math.pi / 2) % (2 * math.pi), GEOM.tile))
    assert pred[0, 0, 1] == pytest.approx(min(want, PHI25), abs=1e-6)


def test_shape_mismatch_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"current poses must have shape \(2, 2, 3\)"):
        predicted_poses(strip_to_tile(), np.zeros((3, 3, 3)), GEOM)


@settings(max_examples=80)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 3),
            st.integers(0, 2),
            st.integers(0, 1),
            st.floats(0, 2 * math.pi),
            st.floats(0, 0.5),
            st.sampled_from([10.0, 60.0, 130.0]),
        ),
        min_size=1,
        max_size=3,
    ),
    st.integers(0, 3),
)
def test_windowed_check_equals_the_whole_array_check(
    pairs: list[tuple[int, int, int, float, float, float]], yaw: int
) -> None:
    # Pairs of neighbouring tiles (east or south-east) moved together, so that many
    # examples do overstretch the material.
    geom = ArrayGeometry(rows=5, cols=4).with_yaws({(2, 1): yaw})
    poses = np.tile([0.0, 0.0, 90.0], (5, 4, 1))
    for r, c, down, d, p, rr in pairs:
        poses[r, c] = (d, p, rr)
        poses[r + down, c + 1] = ((d + 2.0) % (2 * math.pi), p / 2, 140.0 - rr)
    got = material_violations(poses, geom)
    want = check_material(poses, geom)
    assert [(v.tile_a, v.tile_b, v.kind) for v in got] == [
        (v.tile_a, v.tile_b, v.kind) for v in want
    ]
    for g, w in zip(got, want, strict=True):
        assert g.value == pytest.approx(w.value, rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("eighths", range(8))
def test_windowed_check_sees_every_neighbour_of_a_lone_tilted_tile(eighths: int) -> None:
    # One tile high and steep, its eight neighbours neutral: the window must reach
    # each side (the violating neighbour depends on the tilt direction).
    geom = ArrayGeometry(rows=5, cols=4)
    poses = np.tile([0.0, 0.0, 90.0], (5, 4, 1))
    poses[2, 2] = (eighths * math.pi / 4, 0.5, 130.0)
    want = check_material(poses, geom)
    assert want
    got = material_violations(poses, geom)
    assert [(v.tile_a, v.tile_b, v.kind) for v in got] == [
        (v.tile_a, v.tile_b, v.kind) for v in want
    ]
