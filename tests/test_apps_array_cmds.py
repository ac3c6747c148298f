"""``tilenet discover``, ``tilenet tile``, ``tilenet sim``: in-process, sim:// in virtual time."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import types

import numpy as np
import pytest

from apps import sim_cmd
from apps.cli import build_parser, main
from apps.discover_cmd import render
from apps.tile_cmd import _zero_for_reference
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, VirtualArrayConfig, run_virtual
from tilenet.host import DEFAULT_RETRY, ArrayClient


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one line, no usage dump
    return lines[0]


# --------------------------------------------------------------------------- discover


def test_discover_json_describes_a_complete_3x3(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(["discover", "--port", "sim://3x3?seed=2", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["grid"] == [3, 3]
    assert doc["complete"] is True
    assert len(doc["tiles"]) == 9
    assert {(t["row"], t["col"]) for t in doc["tiles"]} == {
        (r, c) for r in range(3) for c in range(3)
    }
    assert all(t["version_ok"] and t["firmware"].startswith("tilenet-agent") for t in doc["tiles"])
    corner = next(t for t in doc["tiles"] if (t["row"], t["col"]) == (0, 0))
    statuses = {link["port"]: link["status"] for link in corner["links"]}
    assert statuses == {"N": "edge", "E": "ok", "S": "ok", "W": "edge"}


def test_discover_prints_the_grid(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["discover", "--port", "sim://2x3"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("array 2x3, root (0, 0), 6 tile(s) answered")
    assert "[^0]---[^0]---[^0]" in lines[2]
    assert "[^0]---[^0]---[^0]" in lines[4]
    assert lines[3].count("|") == 3
    assert any(line.startswith("firmware: 'tilenet-agent") and "x6" in line for line in lines)


def test_discover_exits_1_when_tiles_are_missing(capsys: pytest.CaptureFixture[str]) -> None:
    # Exit codes (apps.exit_codes): 1, "the work ran and the answer is no" (was 4).
    code, out, _ = _run(["discover", "--port", "sim://2x2", "--array", "2x3", "--json"], capsys)
    assert code == 1
    doc = json.loads(out)
    assert doc["missing"] == [[0, 2], [1, 2]]
    assert doc["complete"] is False


def test_render_marks_missing_rotated_and_miswired_tiles() -> None:
    from firmware_proto.addresses import Port
    from sim.virtual_array import swapped_ports
    from tilenet.geometry import ArrayGeometry

    async def topology(cfg: VirtualArrayConfig) -> object:
        async with VirtualArray(3, 3, cfg) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s, grid=(3, 3))
            await client.enumerate()
            return await client.discover()

    geom = ArrayGeometry(rows=3, cols=3).with_yaws({(0, 2): 1})
    missing = run_virtual(
        lambda: topology(VirtualArrayConfig(array=geom, missing=frozenset({(2, 2)})))
    )
    text = render(missing)  # type: ignore[arg-type]
    assert "PROBLEMS BELOW" in text.splitlines()[0]
    assert " ?? " in text
    assert "[<1]" in text  # (0, 2): a quarter turn CCW, its N faces array W
    assert "missing: tile (2, 2) did not answer" in text
    assert "down:" not in text  # links to a missing tile are explained by the tile
    rewired = run_virtual(
        lambda: topology(VirtualArrayConfig(rewire=swapped_ports((1, 1), Port.S, Port.W)))
    )
    text = render(rewired)  # type: ignore[arg-type]
    assert "!" in "".join(text.splitlines()[2:7])  # a miswired link in the grid
    assert "miswired: tile (1, 1)" in text


# --------------------------------------------------------------------------- tile


def test_tile_ping_reports_hops(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(
        ["tile", "--port", "sim://3x3", "--tile", "2,2", "ping", "--count", "2"], capsys
    )
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2
    assert lines[1].startswith("pong from (2, 2): nonce 1, 4 hop(s), ")


def test_tile_pose_waits_until_reached(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(
        ["tile", "--port", "sim://2x2", "--tile", "1,1", "pose", "0.5", "0.2", "100", "--wait"],
        capsys,
    )
    assert code == 0, err
    taken, reached = out.splitlines()
    assert taken == "pose taken by (1, 1): δ 0.5000 rad, φ 0.2000 rad, r 100.00 mm"
    values = [float(x.split()[1]) for x in reached.removeprefix("reached: ").split(", ")]
    assert values[:2] == pytest.approx([0.5, 0.2], abs=5e-3)  # rad
    assert values[2] == pytest.approx(100.0, abs=0.2)  # mm


def test_tile_unreachable_pose_is_refused_with_exit_4(capsys: pytest.CaptureFixture[str]) -> None:
    # Exit codes (apps.exit_codes): 4, refused (was 3, now "cannot reach").
    code, out, err = _run(["tile", "--port", "sim://1x1", "pose", "0", "1.5", "100"], capsys)
    assert code == 4
    assert out == ""
    assert err.startswith("tilenet tile: error: refused: UNREACHABLE_POSE (detail ")
    assert len(err.strip().splitlines()) == 1
    code, out, _ = _run(
        ["tile", "--port", "sim://1x1", "pose", "0", "1.5", "100", "--saturate"], capsys
    )
    assert code == 0
    assert "(saturated: φ lowered)" in out


@pytest.mark.parametrize(
    ("action", "expected"),
    [
        (["hold"], "hold: acknowledged by (0, 1)"),
        (["stop"], "stop: acknowledged by (0, 1)"),
        (["vibrate", "--amplitude", "5", "--frequency", "2"], "vibrate: acknowledged by (0, 1)"),
        (["estop"], "estop: acknowledged by (0, 1)"),
        (["estop", "--all"], "emergency stop broadcast to every tile (not acknowledged)"),
        (["resume"], "resume: acknowledged by (0, 1)"),
        (["calibrate"], "tile (0, 1): zero counts [0, 0, 0], reversed legs none, persisted False"),
    ],
)
def test_tile_simple_actions(
    action: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(["tile", "--port", "sim://1x2", "--tile", "0,1", *action], capsys)
    assert code == 0, err
    assert out.strip() == expected


def test_tile_state_shows_mode_pose_and_counters(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["tile", "--port", "sim://1x1", "state"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "tile (0, 0): mode IDLE, moving False, faults NOT_CALIBRATED"
    assert lines[1].startswith("  pose (array frame): δ 0.0000 rad, φ 0.0000 rad, r ")
    assert float(lines[1].split()[-2]) == pytest.approx(90.0, abs=0.1)  # encoder-quantised
    assert lines[4].startswith("  executed ")


def test_calibrate_reference_makes_the_legs_read_the_reference() -> None:
    reference = (0.3, 0.5, 0.7)

    async def scenario() -> tuple[np.ndarray, tuple[int, ...]]:
        async with VirtualArray(1, 1) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s, grid=(1, 1))
            await client.enumerate()
            cal = await client.calibration((0, 0))
            state = await client.state((0, 0))
            rev = (False, True, False)
            zero = _zero_for_reference(cal.zero, cal.reversed, state.joint_measured, reference, rev)
            await client.set_calibration((0, 0), zero, rev)
            await asyncio.sleep(0.1)
            stored = await client.calibration((0, 0))
            assert stored.persisted
            return np.array((await client.state((0, 0))).joint_measured), stored.zero

    measured, zero = run_virtual(scenario)
    assert measured == pytest.approx(reference, abs=2 * 2 * np.pi / 16384)
    assert all(0 <= z < 16384 for z in zero)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["tile", "--port", "sim://2x2", "--tile", "1", "ping"], "expected ROW,COL"),
        (["tile", "--port", "sim://2x2"], "required: ACTION"),
        (["tile", "ping"], "--port"),
        (["tile", "--port", "sim://2x2", "ping", "--count", "0"], "--count: must be a whole"),
        (["tile", "--port", "sim://2x2", "calibrate", "--zero", "1,2"], "three encoder counts"),
        (["tile", "--port", "sim://2x2", "--timeout", "0", "state"], "--timeout: must be a time"),
        (["discover", "--port", "sim://2x2", "--array", "0x3"], "array size must be"),
        (["sim", "serve", "--array", "2x"], "expected ROWSxCOLS"),
        (["sim", "serve", "--array", "2x2", "--missing", "5,5"], "outside the 2x2 array"),
        (["sim", "serve", "--missing", "0,0"], "cannot be --missing"),
        (["sim", "serve", "--yaw", "1,1=4"], "quarter turns 0..3"),
        (["sim"], "required: SIMCOMMAND"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _usage_error(argv, capsys)
    assert line.startswith("tilenet")
    assert fragment in line


@pytest.mark.parametrize("cmd", [["discover"], ["tile", "--tile", "0,0", "ping"]])
def test_a_missing_port_is_one_clear_line_and_exit_3(
    cmd: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    # Exit codes (apps.exit_codes): 3, cannot reach (was 1).
    port = "/dev/ttyTILENET_NOPE"
    argv = [cmd[0], "--port", port, *cmd[1:]]
    code, out, err = _run(argv, capsys)
    assert code == 3
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"tilenet {cmd[0]}: error: cannot open {port}")


def test_other_modules_can_add_sim_subcommands(monkeypatch: pytest.MonkeyPatch) -> None:
    module = types.ModuleType("apps_test_sim_run")

    def register(sim_sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
        p = sim_sub.add_parser("run", help="test")
        p.set_defaults(func=lambda args: 42)

    module.register = register  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "apps_test_sim_run", module)
    monkeypatch.setattr(sim_cmd, "SIM_COMMANDS", ("apps_test_sim_run", "apps.no_such_sim_cmd"))
    args = build_parser().parse_args(["sim", "run"])
    assert args.func(args) == 42
    args = build_parser().parse_args(["sim", "serve", "--array", "3x5", "--yaw", "1,1=2"])
    assert args.array == (3, 5)
    assert args.yaw == [((1, 1), 2)]
