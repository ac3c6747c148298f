"""The simulated Motive through the CLI: ``tilenet sim serve --object`` streams the object
as NatNet on loopback (a real client connects and tracks it), and ``tilenet calibrate``
recovers the mocap → array transform from a marker moved over the tiles, written where
``tilenet run --calibration`` reads it."""

from __future__ import annotations

import asyncio
import math
import socket
from pathlib import Path

import numpy as np
import pytest

from apps.cli import main
from tests.cli_served import LoopThread, ServedArray, free_udp_port_pair, popen
from tilenet.geometry import ArrayGeometry
from tilenet.tracking import NatNetClient, load_transform
from tilenet.tracking.calibration import RigidTransform
from tilenet.tracking.mocap_frame import MotiveFrame


async def _track(url: str, object_id: int) -> tuple[tuple[float, float, float], bool, int]:
    client = NatNetClient.from_url(url, object_id)
    async with client, asyncio.timeout(20):
        while True:
            sample = await client.sample()
            if sample.valid:
                return sample.position, client.ready, client.stats.parse_errors


def test_sim_serve_streams_the_object_as_motive() -> None:
    port = free_udp_port_pair()
    with ServedArray(
        "--array", "2x2", "--object", "puck", "--start", "130.5,-130.5",
        "--object-id", "7", "--motive-port", str(port), "--duration", "120",
    ) as served:  # fmt: skip
        assert served.tracker == f"natnet://127.0.0.1:{port}?data_port={port + 1}"
        position, ready, errors = asyncio.run(_track(served.tracker, 7))
    # The puck at rest where it was put, seen through the real NatNet 3.0 path.
    assert position[0] == pytest.approx(130.5, abs=0.5)
    assert position[1] == pytest.approx(-130.5, abs=0.5)
    assert ready  # the server answered connect with its version
    assert errors == 0
    assert "puck last at (130.5, -130.5) mm" in served.stderr
    assert "NatNet frame(s) sent" in served.stderr


def test_a_busy_motive_port_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    port = free_udp_port_pair()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", port))
        code = main(
            ["sim", "serve", "--array", "1x1", "--object", "cube", "--motive-port", str(port)]
        )
    out, err = capsys.readouterr()
    assert code == 3
    assert out == ""  # no pty path printed: nothing is served
    assert err.count("\n") == 1
    assert err.startswith(f"tilenet sim serve: error: port {port}/{port + 1}: ")


class _Marker(LoopThread):
    """A simulated Motive on its own thread streaming rigid body 9 where :attr:`at` says
    (array frame, mm), as seen through ``array_from_mocap`` (its inverse is streamed)."""

    def __init__(self, array_from_mocap: RigidTransform) -> None:
        super().__init__()
        self.frame = MotiveFrame(array_from_mocap=array_from_mocap)
        self.at = (0.0, 0.0, 90.0)
        self.url = ""

    async def serve(self, stop: asyncio.Event) -> None:
        from sim.motive import BodyPose, SimulatedMotive

        async with SimulatedMotive(
            lambda: [BodyPose(9, self.at)], mode="unicast", motive_frame=self.frame
        ) as motive:
            self.url = motive.url
            self.started()
            await stop.wait()


def test_calibrate_with_a_marker_on_the_tiles(tmp_path: Path) -> None:
    truth = RigidTransform.from_yaw(math.radians(30.0), (412.0, -95.0, -20.0))
    geometry = ArrayGeometry(rows=2, cols=2)
    out_file = tmp_path / "calibration.json"
    with _Marker(truth) as marker:
        proc = popen(
            "calibrate", "--tracker", marker.url, "--object-id", "9", "--array", "2x2",
            "--samples", "30", "--out", str(out_file),
        )  # fmt: skip
        assert proc.stderr is not None
        assert proc.stdin is not None
        prompts = 0
        for line in proc.stderr:
            if line.startswith("put the marker on tile"):
                r, c = (int(v) for v in line.split("(")[1].split(")")[0].split(","))
                marker.at = (*geometry.tile_centre(r, c), 90.0)
                prompts += 1
                proc.stdin.write("\n")
                proc.stdin.flush()
            if prompts == 4 and line.startswith("tile (1, 1): marker at"):
                break
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert prompts == 4  # the four corners of --array 2x2
    assert "fit (2d, 4 points): rms 0.00 mm" in out
    assert f"wrote {out_file}: use tilenet run --calibration {out_file}" in out
    fitted = load_transform(out_file)
    assert np.allclose(fitted.rotation, truth.rotation, atol=1e-5)
    assert np.allclose(fitted.translation, truth.translation, atol=0.05)


def test_calibrate_from_a_points_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth = RigidTransform.from_yaw(math.radians(-12.0), (-30.0, 55.0, 0.0))
    mocap_from_array = truth.inverse()
    geometry = ArrayGeometry(rows=3, cols=3)
    lines = []
    for rc in [(0, 0), (0, 2), (2, 0), (1, 1)]:
        p = mocap_from_array.apply([*geometry.tile_centre(*rc), 90.0])
        lines.append(f"[[point]]\ntile = [{rc[0]}, {rc[1]}]\nmocap_mm = {list(map(float, p))}\n")
    points = tmp_path / "measured.toml"
    points.write_text("".join(lines))
    out_file = tmp_path / "c.json"
    code = main(["calibrate", "--points", str(points), "--array", "3x3", "--out", str(out_file)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "fit (2d, 4 points)" in out
    assert np.allclose(load_transform(out_file).rotation, truth.rotation, atol=1e-6)
