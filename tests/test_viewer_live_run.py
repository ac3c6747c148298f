"""The live view during ``tilenet run`` — over a real pty against ``tilenet sim serve``
with the simulated Motive (the rehearsal of ``tests/test_cli_rehearsal.py``), in real
time, with ``--view`` serving Rerun's web viewer and ``--view-save`` keeping what it
was sent.

What is checked is what the viewer was given, read back from the ``.rrd`` with
Rerun's own reader and set against the run's recording (``--record``): the plates
come from the tiles' StateReports (``tile_state``: FK of the measured joints — an
array run has no simulator's ``plates`` records), the tracked object, its target,
the route and the region states are there at the records' times, the entities are
the sim-run view's less what only a simulator knows, and ``tilenet view`` of the
recording logs the same entities at the same times as the live run.

Slow (a real-time run of ≈ 20 s plus the array's start): ``make test-slow``. It
does not ask for the target to be reached (the rehearsal test does): the view is
under test, and the picture of a run that fails is as much the point.
"""

from __future__ import annotations

import json
import math
import re
import socket
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim.closed_loop import SimRunSpec, simulate
from sim.physics import ObjectKind
from sim.viewer_feed import SimViewFeed
from tests.cli_served import ServedArray, free_udp_port_pair, tilenet
from tilenet.geometry import ArrayGeometry
from tilenet.viewer.entities import MemoryBackend
from tilenet.viewer.scene import Scene
from tilenet.viewer.shapes import plate_boxes

pytestmark = pytest.mark.slow
pytest.importorskip("rerun", reason="the viewer extra (rerun-sdk) is not installed")

TILES = [(r, c) for r in range(4) for c in range(4)]
#: What only a simulation knows (the sheet, the objects' true poses, the setpoint
#: loop's current setpoints): an array run's view is the sim run's without these.
SIM_ONLY = {"/world/sheet", "/world/objects/0"} | {
    f"/timeline/joints/r{r}c{c}/setpoint" for r, c in TILES
}


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rrd(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Entity path → its rows, each {column: value} with ``time`` in s (NaN: static)."""
    from rerun.chunk import RrdReader

    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        columns = {
            name: batch.column(i).to_pylist()
            for i, name in enumerate(names)
            if ":" in name  # the components (not the row id, log_time, time)
        }
        if "time" in names:
            ns = batch.column(names.index("time")).cast("int64").to_numpy(zero_copy_only=False)
            times = [float(t) / 1e9 for t in ns]
        else:
            times = [float("nan")] * chunk.num_rows
        for k, t in enumerate(times):
            out[chunk.entity_path].append({"time": t, **{n: v[k] for n, v in columns.items()}})
    return dict(out)


def _times(rows: list[dict[str, Any]]) -> list[float]:
    """The rows' times (s), sorted, to the µs; static rows (the series' names) left out."""
    return sorted(round(r["time"], 6) for r in rows if not math.isnan(r["time"]))


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """(the live view's .rrd, the run's recording, run's stderr) of one watched rehearsal."""
    folder = tmp_path_factory.mktemp("live")
    config = folder / "watch.toml"
    config.write_text("[runtime]\npoll_s = 0.2  # plates five times a second\n")
    rrd, rec = folder / "live.rrd", folder / "run.jsonl"
    web, grpc = _free_tcp_port(), _free_tcp_port()
    with ServedArray(
        "--array", "4x4", "--object", "cube", "--start=-130.5,130.5",
        "--motive-port", str(free_udp_port_pair()), "--duration", "900",
    ) as served:  # fmt: skip
        run = tilenet(
            "run", "--port", served.port, "--tracker", served.tracker, "--object-id", "1",
            "--target", "130.5,130.5", "--max-time", "20", "--config", str(config),
            "--view", "--view-port", str(web), "--view-grpc-port", str(grpc),
            "--view-hold", "0", "--view-save", str(rrd), "--record", str(rec), "--quiet",
            timeout=400,
        )  # fmt: skip
    # 0 reached, 1 not reached: the run ran either way (2, 3, 70 would be a failure).
    assert run.returncode in (0, 1), run.stdout + run.stderr
    assert re.search(rf"viewer: open http://127\.0\.0\.1:{web}/\?url=\S+{grpc}", run.stderr), (
        run.stderr
    )
    assert "Traceback" not in run.stderr
    return rrd, rec, run.stderr


def _records(rec: Path) -> tuple[list[dict[str, Any]], float]:
    """The recording's records and the scene's t₀ (the first record's time)."""
    records = [json.loads(line) for line in rec.read_text().splitlines()]
    t0 = next(r["t"] for r in records if r.get("t") is not None)
    return records, t0


def test_plates_are_fk_of_the_tiles_state_reports(live_run: tuple[Path, Path, str]) -> None:
    rrd, rec, _ = live_run
    rows = _rrd(rrd)
    records, t0 = _records(rec)
    states = [r for r in records if r["kind"] == "tile_state"]
    assert not [r for r in records if r["kind"] == "plates"]  # no simulator's truth here
    # On an idle machine all 16 report; on a loaded one the served array misses
    # deadlines and tiles die before their first report (their plates stay neutral).
    reported = {tuple(r["tile"]) for r in states}
    assert reported, "no tile reported"
    assert reported <= set(TILES), reported
    plates = rows["/world/plates"]
    # Every plates row is at the time of a state poll (a StateReport moved a plate)
    # or of a command set (it recoloured the serving plates), and each poll is one.
    polls = {round(r["t"] - t0, 6) for r in states}
    commands = {round(r["t"] - t0, 6) for r in records if r["kind"] == "commands"}
    assert set(_times(plates)) <= polls | commands
    assert min(polls) in set(_times(plates))  # the first reports drew the plates
    assert len(plates) >= 2
    # The last plates row: every tile's plate by FK of its last reported joint angles.
    theta = np.full((4, 4, 3), np.nan)
    for r in states:
        theta[tuple(r["tile"])] = r["theta_measured"]
    want = plate_boxes(theta, np.zeros((4, 4)), ArrayGeometry(rows=4, cols=4))
    # (A poll's reports share its time, and each that moved a plate re-logged them:
    # the last of the rows at the last time is the picture; the reader's row order
    # within a time is not promised, so one of them must be it.)
    t_last = max(_times(plates))
    at_last = [np.array(p["Boxes3D:centers"]) for p in plates if round(p["time"], 6) == t_last]
    assert any(np.allclose(c, want.centres, atol=0.01) for c in at_last), (at_last, want)
    assert plates[-1]["Boxes3D:labels"] == [f"{r},{c}" for r, c in TILES]
    # Each tile's measured-joint timeline: one sample per report, its values.
    for tile in sorted(reported):
        mine = [r for r in states if tuple(r["tile"]) == tile]
        got = rows[f"/timeline/joints/r{tile[0]}c{tile[1]}/measured"]
        assert _times(got) == sorted(round(r["t"] - t0, 6) for r in mine)
        last_row = max((g for g in got if not math.isnan(g["time"])), key=lambda g: g["time"])
        assert np.allclose(last_row["Scalars:scalars"], mine[-1]["theta_measured"], atol=1e-6)


def test_tracked_object_target_route_and_regions(live_run: tuple[Path, Path, str]) -> None:
    rrd, rec, _ = live_run
    rows = _rrd(rrd)
    records, t0 = _records(rec)
    tracks = [r for r in records if r["kind"] == "track" and r.get("valid", True)]
    assert tracks, "the simulated Motive's cube was tracked"
    assert _times(rows["/world/tracked/0"]) == sorted(round(r["t"] - t0, 6) for r in tracks)
    first = min(rows["/world/tracked/0"], key=lambda row: row["time"])
    assert np.allclose(first["Points3D:positions"][0][:2], (-130.5, 130.5), atol=25.0)
    assert np.allclose(rows["/world/targets/0"][-1]["Points3D:positions"][0][:2], (130.5, 130.5))
    entered = [
        r for r in records if r["kind"] == "event" and r["event"] == "region_entered" and r["path"]
    ]
    assert entered, "the route was planned"
    route = rows["/world/route/0"]
    assert _times(route) == sorted(round(r["t"] - t0, 6) for r in entered)
    # The first route runs from the cube's region (TILE(1,1)) to the target's (TILE(1,2)).
    assert entered[0]["path"][0] == "TILE(1,1)"
    assert entered[0]["path"][-1] == "TILE(1,2)"
    assert len(route[0]["LineStrips3D:strips"][0]) == len(entered[0]["path"])
    # Region colours follow the state machine: re-logged at state records only.
    state_times = {
        round(r["t"] - t0, 6) for r in records if r["kind"] in ("state", "event", "outcome")
    }
    assert set(_times(rows["/world/regions"])) <= state_times | {0.0}
    assert len(rows["/world/regions"]) >= 2
    assert rows["/timeline/link"], "the link counters"


def _sim_view_paths() -> set[str]:
    """The entity paths of a short 4×4 sim run's view (one cube), Rerun-style."""
    spec = SimRunSpec(
        rows=4, cols=4, object=ObjectKind.CUBE, start=(-130.5, 130.5),
        targets=((130.5, 130.5),), timeout_s=1.5,
    )  # fmt: skip
    backend = MemoryBackend()
    feed = SimViewFeed(Scene(backend))
    simulate(spec, watcher=feed)
    feed.close()
    return {"/" + p for p in backend.paths()}


def test_the_entities_are_the_sim_views_and_replay_the_same(
    live_run: tuple[Path, Path, str], tmp_path: Path
) -> None:
    rrd, rec, _ = live_run
    live = _rrd(rrd)
    paths = set(live) - {"/__properties"}
    records, _ = _records(rec)
    reported = {tuple(r["tile"]) for r in records if r["kind"] == "tile_state"}
    joints = {f"/timeline/joints/r{r}c{c}/{w}" for r, c in reported for w in ("measured", "target")}
    assert paths & SIM_ONLY == set()
    assert joints <= paths
    sim = _sim_view_paths() - SIM_ONLY
    sim_joints = {p for p in sim if p.startswith("/timeline/joints/")}
    # "/world" (the view coordinates) is the Rerun backend's own.
    assert paths - joints == sim - sim_joints | {"/world"}
    replay_rrd = tmp_path / "replay.rrd"
    view = tilenet("view", str(rec), "--no-serve", "--save", str(replay_rrd), timeout=300)
    assert view.returncode == 0, view.stderr
    replay = _rrd(replay_rrd)
    assert set(replay) - {"/__properties"} == paths
    for path in paths:
        a, b = np.array(_times(live[path])), np.array(_times(replay[path]))
        assert a.shape == b.shape, path
        assert np.allclose(a, b), path
