"""What the Rerun backend logs, read back from its .rrd with Rerun's own reader; and
the served web viewer loaded in headless Chromium.

Needs the ``viewer`` extra (``rerun-sdk``): skipped without it. The page test
also needs Chromium (Debian's ``chromium``): skipped without it.
"""

from __future__ import annotations

import json
import socket
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from sim.closed_loop import SimRunSpec, simulate
from sim.physics import ObjectKind
from sim.viewer_feed import SimViewFeed
from tilenet.viewer.records import read_recording
from tilenet.viewer.scene import Scene

pytest.importorskip("rerun", reason="the viewer extra (rerun-sdk) is not installed")

from tilenet.viewer.browser import find_chromium, image_is_blank, screenshot
from tilenet.viewer.rerun_backend import RerunBackend

SPEC = SimRunSpec(
    rows=2,
    cols=2,
    object=ObjectKind.PUCK,
    start=(-130.5, 130.5),
    targets=((130.5, 130.5),),
    timeout_s=2.0,
)


def _rrd_rows(path: Path) -> dict[str, list[float]]:
    """Entity path → the ``time`` (s) of every row logged there (static rows: NaN)."""
    from rerun.chunk import RrdReader

    out: dict[str, list[float]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "time" in names:
            times = batch.column(names.index("time")).cast("int64").to_numpy(zero_copy_only=False)
            out[chunk.entity_path].extend(float(t) / 1e9 for t in times)
        else:
            out[chunk.entity_path].extend([float("nan")] * chunk.num_rows)
    return dict(out)


@pytest.fixture(scope="module")
def watched(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(live .rrd, the run's JSON-lines recording) of one watched short run."""
    folder = tmp_path_factory.mktemp("rerun")
    live = folder / "live.rrd"
    backend = RerunBackend(save=live)
    feed = SimViewFeed(Scene(backend))
    result = simulate(SPEC, watcher=feed)
    feed.close()
    backend.shutdown()
    rec = folder / "run.jsonl"
    rec.write_text(result.record)
    return live, rec


def test_rrd_holds_plates_objects_and_timelines(watched: tuple[Path, Path]) -> None:
    live, rec = watched
    rows = _rrd_rows(live)
    for path in (
        "/world/array",
        "/world/regions",
        "/world/plates",
        "/world/sheet",
        "/world/objects/0",
        "/world/tracked/0",
        "/world/targets/0",
        "/timeline/distance/0",
        "/timeline/joints/r0c0/measured",
        "/timeline/link",
    ):
        assert path in rows, path
    records = [json.loads(line) for line in rec.read_text().splitlines()]
    t0 = next(r["t"] for r in records if "t" in r)
    recs = [r for r in records if r["kind"] == "plates"]
    plates = [
        r["t"] - t0
        for prev, r in zip([None, *recs], recs, strict=False)
        if prev is None or r["theta_measured"] != prev["theta_measured"]
    ]
    objects = [r["t"] - t0 for r in records if r["kind"] == "objects"]
    # Every plates record (pose rate) that moved a plate is a row at its own time.
    got = np.array(sorted(rows["/world/plates"]))
    assert set(np.round(plates, 6)) <= set(np.round(got, 6))
    assert np.allclose(sorted(rows["/world/objects/0"]), objects, atol=1e-9)


def test_replayed_rrd_has_the_live_entities(watched: tuple[Path, Path], tmp_path: Path) -> None:
    live, rec = watched
    replay = tmp_path / "replay.rrd"
    backend = RerunBackend(save=replay)
    header, records = read_recording(rec)
    scene = Scene(backend)
    scene.handle(header)
    scene.handle_all(records)
    backend.shutdown()
    a, b = _rrd_rows(live), _rrd_rows(replay)
    drop = {"/__properties"}
    assert set(a) - drop == set(b) - drop
    for path in set(a) - drop:
        assert np.allclose(np.sort(a[path]), np.sort(b[path]), equal_nan=True), path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_served_viewer_page_is_not_blank(watched: tuple[Path, Path], tmp_path: Path) -> None:
    if find_chromium() is None:
        pytest.skip("no Chromium (Debian: apt-get install chromium)")
    _, rec = watched
    backend = RerunBackend(serve=True, grpc_port=_free_port(), web_port=_free_port())
    try:
        header, records = read_recording(rec)
        scene = Scene(backend)
        scene.handle(header)
        scene.handle_all(records)
        assert backend.url is not None
        # Strongly coloured pixels, measured at this size: Rerun's empty viewer 0.14 %,
        # this 2×2 scene 2.0 % (its camera frames the small array in a corner), a
        # 4×4 scene ≈ 10 %. 1 % tells them apart.
        png = screenshot(
            backend.url, tmp_path / "page.png", size=(1280, 720), timeout_s=240, min_fraction=0.01
        )
        assert not image_is_blank(png.read_bytes(), min_fraction=0.01)
    finally:
        backend.shutdown()
