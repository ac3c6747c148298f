"""The controller issues the canonical table's poses for a scripted tile → strip → tile
sequence, on a 2×2 (the paper's array) and in the interior of a 4×4."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tilenet.control import CommandKind, Controller, ControllerConfig, Phase
from tilenet.geometry import ArrayGeometry
from tilenet.pose_table import default_pose_table
from tilenet.regions import RegionId, RegionPartition
from tilenet.tracking import TrackingState, TrackSample
from tilenet.transitions import TransitionPoseMap

PHI25 = math.radians(25)
NEUTRAL = (0.0, 0.0, 90.0)
DT = 0.02


def moving_commands(
    rows: int,
    cols: int,
    track: list[tuple[float, float, tuple[float, float]]],
    target: tuple[float, float],
) -> dict[tuple[RegionId, RegionId], np.ndarray]:
    """Step the track; collect the MOVING command poses per (region, next region)."""
    part = RegionPartition(ArrayGeometry(rows=rows, cols=cols))
    # The paper's table as written (φ = polar angle of O_E).
    ctl = Controller(part, target, ControllerConfig(centre_on_tiles=False, phi_meaning="polar"))
    seen: dict[tuple[RegionId, RegionId], np.ndarray] = {}
    for start, end, xy in track:
        for k in range(round((end - start) / DT)):
            t = start + k * DT
            res = ctl.step(t, TrackSample(t, xy[0], xy[1], 25.0), TrackingState.OK)
            st = res.state
            if st.phase is Phase.MOVING:
                assert st.region is not None
                assert st.next_region is not None
                assert set(res.commands.kinds.ravel()) == {CommandKind.MOVE}
                seen[(st.region, st.next_region)] = res.commands.poses.copy()
    return seen


def expect(
    shape: tuple[int, int], poses: dict[tuple[int, int], tuple[float, float, float]]
) -> np.ndarray:
    out = np.empty((*shape, 3))
    out[...] = NEUTRAL
    for t, p in poses.items():
        out[t] = p
    return out


def assert_poses(got: np.ndarray, want: np.ndarray) -> None:
    """Equal with δ on the circle (δ is irrelevant for flat tiles)."""
    assert got.shape == want.shape
    for idx in np.ndindex(got.shape[:2]):
        g, w = got[idx], want[idx]
        assert g[1] == pytest.approx(w[1], abs=1e-12), idx
        assert g[2] == pytest.approx(w[2], abs=1e-12), idx
        if w[1] > 0:
            d = (g[0] - w[0] + math.pi) % (2 * math.pi) - math.pi
            assert d == pytest.approx(0.0, abs=1e-12), idx


def test_2x2_tile_strip_tile_uses_the_paper_table() -> None:
    t00, strip, t01 = (-130.5, 130.5), (0.0, 130.5), (130.5, 130.5)
    seen = moving_commands(2, 2, [(0, 1, t00), (1, 2, strip), (2, 3, t01)], (130.5, -130.5))
    a, s, b = RegionId.tile(0, 0), RegionId.inter_tile((0, 0), (0, 1)), RegionId.tile(0, 1)
    assert set(seen) >= {(a, s), (s, b)}
    # TILE → INTER_TILE, k = 0 exactly as the table: NW tilts 25° toward the strip (east).
    assert_poses(seen[(a, s)], expect((2, 2), {(0, 0): (0.0, PHI25, 90.0)}))
    # INTER_TILE → TILE toward NE: the table's row mirrored — the receiving tile drops
    # to r = 10, the assisting NW tile tilts 25° away from it (west).
    assert_poses(
        seen[(s, b)], expect((2, 2), {(0, 1): (0.0, 0.0, 10.0), (0, 0): (math.pi, PHI25, 90.0)})
    )


def test_2x2_matches_the_symmetry_map_for_every_step_of_a_route() -> None:
    part = RegionPartition(ArrayGeometry(rows=2, cols=2))
    pose_map = TransitionPoseMap(part, default_pose_table().with_phi_meaning("polar"))
    seen = moving_commands(
        2,
        2,
        [
            (0, 1, (-130.5, 130.5)),
            (1, 2, (0.0, 130.5)),
            (2, 3, (130.5, 130.5)),
            (3, 4, (130.5, 0.0)),
        ],
        (130.5, -130.5),
    )
    assert len(seen) == 4
    for (cur, nxt), poses in seen.items():
        assert np.array_equal(poses, pose_map.poses(cur, nxt).as_array())


def test_4x4_interior_sequence_keeps_other_tiles_neutral() -> None:
    geom = ArrayGeometry(rows=4, cols=4)
    x = [geom.tile_centre(1, c)[0] for c in range(4)]
    y = geom.tile_centre(1, 1)[1]
    t11, t12 = (x[1], y), (x[2], y)
    strip = ((x[1] + x[2]) / 2, y)
    target = geom.tile_centre(1, 3)
    seen = moving_commands(4, 4, [(0, 1, t11), (1, 2, strip), (2, 3, t12)], target)
    a, s, b = RegionId.tile(1, 1), RegionId.inter_tile((1, 1), (1, 2)), RegionId.tile(1, 2)
    assert_poses(seen[(a, s)], expect((4, 4), {(1, 1): (0.0, PHI25, 90.0)}))
    assert_poses(
        seen[(s, b)], expect((4, 4), {(1, 2): (0.0, 0.0, 10.0), (1, 1): (math.pi, PHI25, 90.0)})
    )


def test_4x4_southward_move_rotates_the_table() -> None:
    geom = ArrayGeometry(rows=4, cols=4)
    (x, y1), (_, y2) = geom.tile_centre(1, 1), geom.tile_centre(2, 1)
    seen = moving_commands(
        4, 4, [(0, 1, (x, y1)), (1, 2, (x, (y1 + y2) / 2)), (2, 3, (x, y2))], geom.tile_centre(3, 1)
    )
    a, s, b = RegionId.tile(1, 1), RegionId.inter_tile((1, 1), (2, 1)), RegionId.tile(2, 1)
    # Rotated by −π/2: the tilt points south (δ = 3π/2), the assisting tile north.
    assert_poses(seen[(a, s)], expect((4, 4), {(1, 1): (1.5 * math.pi, PHI25, 90.0)}))
    assert_poses(
        seen[(s, b)],
        expect((4, 4), {(2, 1): (0.0, 0.0, 10.0), (1, 1): (0.5 * math.pi, PHI25, 90.0)}),
    )


def test_plate_tilt_meaning_halves_phi() -> None:
    part = RegionPartition(ArrayGeometry(rows=2, cols=2))
    ctl = Controller(
        part, (130.5, -130.5), ControllerConfig(centre_on_tiles=False, phi_meaning="plate_tilt")
    )
    res = None
    for k in range(30):
        t = k * DT
        res = ctl.step(t, TrackSample(t, -130.5, 130.5, 25.0), TrackingState.OK)
    assert res is not None
    assert res.state.phase is Phase.MOVING
    assert res.commands.poses[0, 0, 1] == pytest.approx(PHI25 / 2)
