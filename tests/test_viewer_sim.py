"""What a watched simulation logs: the recording's view records, and live == replayed.

One short closed-loop run (2×2, virtual time) watched by the simulator's view
feed; its recording is read back and replayed through a fresh scene.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from sim.closed_loop import SimRunResult, SimRunSpec, simulate
from sim.physics import ObjectKind
from sim.viewer_feed import SimViewFeed
from tilenet.coordinator import McapRecorder
from tilenet.viewer import entities as ent
from tilenet.viewer.entities import Boxes, EntityValue, Logged, MemoryBackend, Mesh
from tilenet.viewer.records import Record, read_recording
from tilenet.viewer.scene import Scene

SPEC = SimRunSpec(
    rows=2,
    cols=2,
    object=ObjectKind.CUBE,
    start=(-130.5, 130.5),
    targets=((130.5, 130.5),),
    timeout_s=3.0,
    pose_rate_hz=100.0,
    tracker_hz=120.0,
)


class _Run:
    def __init__(self) -> None:
        self.live = MemoryBackend()
        feed = SimViewFeed(Scene(self.live))
        self.result: SimRunResult = simulate(SPEC, watcher=feed)
        feed.close()
        self.records = [json.loads(line) for line in io.StringIO(self.result.record)]

    def of(self, kind: str) -> list[dict[str, object]]:
        return [r for r in self.records if r["kind"] == kind]


@pytest.fixture(scope="module")
def run() -> _Run:
    return _Run()


def _times(recs: list[dict[str, object]]) -> np.ndarray:
    return np.array([r["t"] for r in recs], dtype=np.float64)


def test_watching_does_not_change_the_run(run: _Run) -> None:
    plain = simulate(SPEC)
    assert np.array_equal(plain.trajectory, run.result.trajectory)
    feed_kinds = {"scene", "plates", "objects", "sheet", "target", "link"}
    watched = [
        line
        for line in run.result.record.splitlines()
        if json.loads(line)["kind"] not in feed_kinds
    ]
    assert watched == plain.record.splitlines()


def test_plates_at_the_pose_rate(run: _Run) -> None:
    plates = run.of("plates")
    t = _times(plates)
    # Every pose update of the surface loop, 1/100 s apart, none missing.
    assert np.allclose(np.diff(t), 1 / SPEC.pose_rate_hz, atol=1e-6)
    assert t[-1] - t[0] >= SPEC.timeout_s - 0.05
    for rec in plates:
        theta = np.array(rec["theta_measured"], dtype=np.float64)
        assert theta.shape == (2, 2, 3)  # every tile, every joint
        assert np.all(np.isfinite(theta))
        assert np.all((theta >= -0.01) & (theta <= 7 * np.pi / 18 + 0.01))  # within the limits


def test_objects_at_the_tracker_rate(run: _Run) -> None:
    objs = run.of("objects")
    t = _times(objs)
    assert np.allclose(np.diff(t), 1 / SPEC.tracker_hz, atol=1e-6)
    first = objs[0]["objects"]
    assert isinstance(first, list)
    assert first[0]["key"] == "0"
    assert (first[0]["x"], first[0]["y"]) == pytest.approx(SPEC.start, abs=0.5)
    # The tracker's samples (what the controller saw) carry the physics' positions.
    track = run.of("track")
    assert len(track) > 50


def test_route_and_state_per_step(run: _Run) -> None:
    states = run.of("state")
    t = _times(states)
    tick = 0.02  # the controller's tick (ControllerConfig.runtime.tick_s)
    assert np.allclose(np.diff(t), tick, atol=1e-6)
    assert {s["phase"] for s in states} >= {"STARTING", "CENTRING"}
    entered = [r for r in run.of("event") if r["event"] == "region_entered"]
    assert entered[0]["path"] == ["TILE(0,0)", "INTER_TILE((0,0),(0,1))", "TILE(0,1)"]
    scene = run.of("scene")[0]
    assert scene["geometry"]["rows"] == 2  # type: ignore[index]
    assert scene["objects"][0]["kind"] == "cube"  # type: ignore[index]


def test_live_view_logs_records_at_their_times(run: _Run) -> None:
    t0 = run.records[1]["t"]  # the first timed record (after the header)
    by = run.live.by_path()
    plates = by[ent.PLATES]
    recs = run.of("plates")
    # A plates value at every plates record whose angles changed (at rest the
    # encoders read the same counts and the picture is unchanged).
    moved = [
        r["t"] - t0
        for prev, r in zip([None, *recs], recs, strict=False)
        if prev is None or r["theta_measured"] != prev["theta_measured"]
    ]
    got = np.array([p.t for p in plates if p.t is not None])
    assert len(moved) > 50
    assert set(np.round(moved, 9)) <= set(np.round(got, 9))
    assert isinstance(plates[-1].value, Boxes)
    assert len(plates[-1].value.centres) == 4
    objs = by[ent.object_path("0")]
    assert np.allclose([o.t for o in objs], _times(run.of("objects")) - t0)
    sheet = by[ent.SHEET][-1].value
    assert isinstance(sheet, Mesh)
    assert len(sheet.faces) > 100
    assert np.all(np.isfinite(sheet.vertices))


def _same_value(a: EntityValue, b: EntityValue) -> bool:
    if type(a) is not type(b):
        return False
    for name, x in vars(a).items():
        y = getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if x is None or y is None or not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
        elif isinstance(x, tuple) and x and isinstance(x[0], np.ndarray):
            if len(x) != len(y) or not all(np.array_equal(p, q) for p, q in zip(x, y, strict=True)):
                return False
        elif x != y:
            return False
    return True


def _assert_same(live: list[Logged], replay: list[Logged]) -> None:
    assert [(x.path, x.t) for x in replay] == [(x.path, x.t) for x in live]
    for x, y in zip(live, replay, strict=True):
        assert _same_value(x.value, y.value), x.path


def test_replay_logs_what_the_live_run_logged(run: _Run, tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    path.write_text(run.result.record)
    header, records = read_recording(path)
    replay = MemoryBackend()
    scene = Scene(replay)
    scene.handle(header)
    scene.handle_all(records)
    _assert_same(run.live.logged, replay.logged)


def test_replay_from_mcap_logs_the_same(run: _Run, tmp_path: Path) -> None:
    pytest.importorskip("mcap", reason="the mcap extra is not installed")
    path = tmp_path / "run.mcap"
    with McapRecorder(path) as rec:
        for r in run.records[1:]:
            rec.write(
                r["kind"], r.get("t"), **{k: v for k, v in r.items() if k not in ("kind", "t")}
            )
    header, records = read_recording(path)
    assert header.kind == "header"
    assert [r.kind for r in records] == [r["kind"] for r in run.records[1:]]
    replay = MemoryBackend()
    scene = Scene(replay)
    scene.handle(header)
    scene.handle_all(records)
    _assert_same(run.live.logged, replay.logged)


def test_record_from_dict_keeps_fields() -> None:
    rec = Record.from_dict({"kind": "track", "t": 1, "x": 1.0})
    assert (rec.kind, rec.t, dict(rec.fields)) == ("track", 1.0, {"x": 1.0})
