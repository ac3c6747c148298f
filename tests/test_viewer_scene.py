"""The viewer's scene, shapes, recordings and pacer, without a simulation or an extra."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import joint_angles_from_pose, plate_rotation
from tilenet.regions import RegionPartition
from tilenet.viewer import entities as ent
from tilenet.viewer.entities import Boxes, Lines, MemoryBackend, Points, Scalars
from tilenet.viewer.pacing import WallClockPacer
from tilenet.viewer.records import Record, RecordingError, read_recording
from tilenet.viewer.scene import Scene
from tilenet.viewer.shapes import (
    PHASE_COLOURS,
    PLATE_COLOUR,
    object_colour,
    plate_boxes,
    quaternions_from_matrices,
)


def _matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0, 2 * math.pi),
    st.floats(0, 0.6),
    st.sampled_from(["mirror", "paper"]),
)
def test_quaternions_round_trip_plate_rotations(delta: float, phi: float, model: str) -> None:
    rot = plate_rotation(delta, phi, model)  # type: ignore[arg-type]
    q = quaternions_from_matrices(rot)
    assert q.shape == (4,)
    assert q[3] >= 0
    assert np.allclose(np.linalg.norm(q), 1.0)
    assert np.allclose(_matrix(q), rot, atol=1e-12)


def test_quaternions_of_half_turns() -> None:
    # w = 0: the branches other than the trace one.
    for axis in range(3):
        rot = -np.eye(3)
        rot[axis, axis] = 1.0
        q = quaternions_from_matrices(rot)
        assert np.allclose(_matrix(q), rot)


def _theta(geom: ArrayGeometry, pose: tuple[float, float, float]) -> np.ndarray:
    sol = joint_angles_from_pose(*pose, geom.tile)
    assert bool(sol.ok)
    return np.tile(np.asarray(sol.theta).reshape(3), (geom.rows, geom.cols, 1))


def test_neutral_plates_sit_over_their_tiles() -> None:
    geom = ArrayGeometry(rows=2, cols=3)
    boxes = plate_boxes(_theta(geom, (0.0, 0.0, 90.0)), np.zeros((2, 3)), geom)
    assert boxes.labels == ("0,0", "0,1", "0,2", "1,0", "1,1", "1,2")
    for k, (r, c) in enumerate((r, c) for r in range(2) for c in range(3)):
        x, y = geom.tile_centre(r, c)
        # O_E at r = 90 mm, the box centre half the plate height above it.
        assert np.allclose(
            boxes.centres[k], (x, y, 90.0 + geom.tile.effector_height / 2), atol=1e-6
        )
    assert np.allclose(boxes.quaternions, [0, 0, 0, 1], atol=1e-9)  # type: ignore[arg-type]
    assert np.allclose(boxes.half_sizes[0], (75.0, 75.0, 5.0))


def test_tilted_plate_follows_the_mount() -> None:
    """A tile mounted a quarter turn tilts its plate a quarter turn round from the
    same joint angles: its centre is offset toward array δ = tile δ + π/2."""
    geom = ArrayGeometry(rows=1, cols=1)
    theta = _theta(geom, (0.0, 0.2, 90.0))
    flat = plate_boxes(theta, np.zeros((1, 1)), geom)
    turned = plate_boxes(theta, np.ones((1, 1)), geom)
    off0 = flat.centres[0, :2]
    off1 = turned.centres[0, :2]
    assert off0[0] > 10  # tilted toward +x (δ = 0)
    assert abs(off0[1]) < 1e-6
    assert np.allclose(off1, (-off0[1], off0[0]), atol=1e-6)  # rotated by +90°


def _scene(**kw: float) -> tuple[Scene, MemoryBackend]:
    mem = MemoryBackend()
    return Scene(mem, **kw), mem


def test_scene_draws_geometry_route_state_and_distance() -> None:
    scene, mem = _scene()
    scene.handle(
        Record(
            "header",
            None,
            {"format": "tilenet-run", "rows": 2, "cols": 2, "target": [150.5, -110.5]},
        )
    )
    scene.handle(Record("state", 10.0, {"phase": "STARTING", "region": None, "next": None}))
    path = ["TILE(0,0)", "INTER_TILE((0,0),(0,1))", "TILE(0,1)"]
    scene.handle(
        Record(
            "event",
            10.5,
            {"event": "region_entered", "region": "TILE(0,0)", "previous": None, "path": path},
        )
    )
    scene.handle(
        Record("state", 11.0, {"phase": "CENTRING", "region": "TILE(0,0)", "next": path[1]})
    )
    scene.handle(Record("track", 11.25, {"x": -130.5, "y": 130.5, "z": 120.0, "valid": True}))
    scene.handle(Record("track", 11.3, {"x": None, "y": None, "z": None, "valid": False}))
    by = mem.by_path()
    assert by[ent.ARRAY][0].t is None  # static outline
    part = RegionPartition(ArrayGeometry())
    route = by[ent.route_path("0")][-1].value
    assert isinstance(route, Lines)
    assert np.allclose(route.strips[0][:, :2], [part.region(r).centre for r in path])
    regions = by[ent.REGIONS][-1]
    assert regions.t == pytest.approx(1.0)  # times from the first record's t (10.0)
    assert isinstance(regions.value, Boxes)
    k = regions.value.labels.index("TILE(0,0)")
    assert tuple(regions.value.colours[k]) == PHASE_COLOURS["CENTRING"]  # type: ignore[index]
    dist = by[ent.distance_path("0")]
    assert len(dist) == 1  # the invalid sample is not drawn
    assert dist[0].t == pytest.approx(1.25)
    value = dist[0].value
    assert isinstance(value, Scalars)
    assert value.values[0] == pytest.approx(math.hypot(-130.5 - 150.5, 130.5 + 110.5))
    tracked = by[ent.tracked_path("0")][0].value
    assert isinstance(tracked, Points)
    assert np.allclose(tracked.positions, [[-130.5, 130.5, 120.0]])


def test_scene_tile_state_learns_geometry_and_the_mount() -> None:
    scene, mem = _scene()
    scene.handle(Record("event", 0.0, {"event": "array_ready", "grid": [1, 2]}))
    geom = ArrayGeometry(rows=1, cols=2)
    theta = _theta(geom, (0.3, 0.2, 90.0))[0, 1]
    # The tile reports δ in the array frame: its own 0.3 rad plus a quarter turn.
    pose = [0.3 + math.pi / 2, 0.2, 90.0]
    scene.handle(
        Record(
            "tile_state",
            1.0,
            {
                "tile": [0, 1],
                "pose": pose,
                "theta_measured": theta.tolist(),
                "theta_target": theta.tolist(),
            },
        )
    )
    plates = mem.by_path()[ent.PLATES][-1].value
    assert isinstance(plates, Boxes)
    want = plate_boxes(np.stack([theta * np.nan, theta])[None], np.array([[0, 1]]), geom)
    assert np.allclose(plates.centres[1], want.centres[1])
    assert f"{ent.joints_path(0, 1)}/measured" in mem.paths()
    assert f"{ent.joints_path(0, 1)}/target" in mem.paths()


def test_scene_counts_link_errors() -> None:
    scene, mem = _scene()
    scene.handle(Record("header", None, {"rows": 2, "cols": 2}))
    scene.handle(Record("link", 0.0, {"sent": 10, "retransmissions": 2, "replies": 8}))
    scene.handle(Record("event", 0.5, {"event": "no_reply", "tile": [1, 1], "consecutive": 1}))
    scene.handle(
        Record("event", 0.6, {"event": "link_dead", "tiles": [[0, 0], [0, 1]], "reported_by": []})
    )
    last = mem.by_path()[ent.LINK][-1].value
    assert isinstance(last, Scalars)
    assert last.values == (10.0, 2.0, 1.0, 1.0)
    assert [x.value.level for x in mem.by_path()[ent.LOG]] == ["warning", "error"]  # type: ignore[union-attr]


def test_read_recording_errors(tmp_path: Path) -> None:
    missing = tmp_path / "none.jsonl"
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(missing)
    other = tmp_path / "other.jsonl"
    other.write_text('{"kind": "track", "t": 1}\n')
    with pytest.raises(RecordingError, match="not a tilenet run recording"):
        read_recording(other)
    corrupt = tmp_path / "corrupt.jsonl"
    corrupt.write_text(json.dumps({"kind": "header", "format": "tilenet-run"}) + "\n{oops\n")
    with pytest.raises(RecordingError, match=r"corrupt.jsonl:2: not JSON"):
        read_recording(corrupt)
    bad_t = tmp_path / "bad_t.jsonl"
    bad_t.write_text(
        json.dumps({"kind": "header", "format": "tilenet-run"}) + '\n{"kind": "state", "t": "x"}\n'
    )
    with pytest.raises(RecordingError, match=r":2: 't' must be a number"):
        read_recording(bad_t)


def test_pacer_holds_virtual_time_to_the_wall_clock() -> None:
    wall = [100.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        wall[0] += s

    pacer = WallClockPacer(2.0, clock=lambda: wall[0], sleep=sleep)
    assert pacer.pace(5.0) == 0.0  # the first call sets the origin
    assert pacer.pace(7.0) == pytest.approx(1.0)  # 2 loop s at 2× = 1 wall s
    wall[0] += 3.0  # the run fell behind: no wait, no catching up later
    assert pacer.pace(8.0) == 0.0
    assert slept == [pytest.approx(1.0)]
    assert pacer.waited_s == pytest.approx(1.0)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="speed"):
            WallClockPacer(bad)


def test_commands_colour_the_serving_plates_between_state_polls() -> None:
    """On an array the plates move only at state polls: a command set must recolour
    them at once, and the neutral set (every plate laid flat) serves no object."""
    scene, mem = _scene()
    header = {"format": "tilenet-run", "rows": 2, "cols": 2, "target": [130.5, 130.5]}
    scene.handle(Record("header", None, header))
    everyone = [[r, c, 0.0, 0.0, 90.0] for r in range(2) for c in range(2)]
    scene.handle(Record("commands", 1.0, {"label": "neutral", "move": everyone}))
    scene.handle(Record("commands", 1.02, {"label": "centre TILE(0,1)", "move": [everyone[1]]}))
    scene.handle(Record("commands", 1.04, {"label": "hold", "move": [], "hold": everyone}))
    colours = [
        [tuple(c) for c in item.value.colours]  # type: ignore[union-attr]
        for item in mem.by_path()[ent.PLATES]
    ]
    grey, cube = tuple(PLATE_COLOUR), tuple(object_colour(0))
    assert colours == [[grey] * 4, [grey, cube, grey, grey], [grey] * 4]
    assert [item.t for item in mem.by_path()[ent.PLATES]] == pytest.approx([0.0, 0.02, 0.04])
