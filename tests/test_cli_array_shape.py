"""The array's shape comes from enumeration, a wrong ``--array`` is refused and never
sticks, a stale size left by another host is cleared, and a running array is looked up
without being re-enumerated.

In-process (:class:`~sim.virtual_array.VirtualArray`, virtual time) for what the tiles
believe; over a served pty (``tilenet sim serve`` in a subprocess) for the user's path:
several programs one after another against the same array, never restarted.
"""

from __future__ import annotations

import json

import pytest

from firmware_proto import messages as m
from firmware_proto.addresses import LOCAL
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, run_virtual
from tests.cli_served import ServedArray, tilenet
from tilenet.host import DEFAULT_RETRY, ArrayClient


def _grid_sizes(va: VirtualArray) -> set[tuple[int, int]]:
    return {(agent.state.grid_rows, agent.state.grid_cols) for _, agent in va.tiles()}


def test_enumeration_never_tells_the_tiles_a_size() -> None:
    async def scenario() -> tuple[set[tuple[int, int]], int]:
        async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            client = ArrayClient(s, grid=(2, 2))  # a mistyped --array
            await client.enumerate(settle_s=0.3)
            topo = await client.discover()
            return _grid_sizes(va), len(topo)

    sizes, answered = run_virtual(scenario)
    assert sizes == {(0, 0)}  # "unknown": no tile drops frames to the rest of the array
    assert answered == 9


def test_a_size_left_by_another_host_is_cleared() -> None:
    async def scenario() -> tuple[int, int, set[tuple[int, int]], bool]:
        async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            # An older host announced 2×2 on this 3×3: the tiles keep it (§7.4.4) ...
            await s.command(m.Enumerate(0, 0, 0, 2, 2), dst=LOCAL)
            client = ArrayClient(s)
            await client.discover()
            stale = len(await client.survey())
            # ... until a new enumeration, whose fresh epoch resets every tile (§7.4.4).
            await client.enumerate(settle_s=0.3)
            topo = await client.discover()
            return stale, len(topo), _grid_sizes(va), topo.complete

    stale, answered, sizes, complete = run_virtual(scenario)
    assert stale == 4  # what the bug looked like: 9 tiles, 4 reachable
    assert answered == 9
    assert complete
    assert sizes == {(0, 0)}


def test_attach_and_survey_leave_a_running_array_alone() -> None:
    async def scenario() -> tuple[bool, tuple[int, int], int, list[m.Message]]:
        async with VirtualArray(2, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as s:
            first = ArrayClient(s)
            await first.enumerate(settle_s=0.3)
            await first.discover()
            s.drain_unsolicited()
            later = ArrayClient(s, root=(5, 5))  # a later program, wrong default root
            with s.capture() as seen:
                attached = await later.attach()
                topo = await later.survey()
            return attached, later.root, len(topo), list(seen)

    attached, root, answered, seen = run_virtual(scenario)
    assert attached
    assert root == (0, 0)  # learnt from the USB tile's reply, not assumed
    assert answered == 6
    acks = [msg.body for msg in seen if isinstance(msg.body, m.Ack)]
    assert all(a.request_type != m.Enumerate.TYPE for a in acks)
    # A re-enumeration would have made every tile report its new identity.
    assert not any(isinstance(msg.body, m.NeighbourReport) and msg.flags == 0 for msg in seen)


def test_run_plans_on_the_shape_that_answers(capsys: pytest.CaptureFixture[str]) -> None:
    from apps.cli import main

    # On a 3×3 the points are TILE(0,0) → TILE(1,1); a 2×2 assumed would make them
    # TILE(0,0) → TILE(1,1) of another array (the wrong tiles).
    code = main(
        [
            "run",
            "--port",
            "sim://3x3",
            "--start=-261,261",
            "--target=0,0",
            "--dry-run",
            "--json",
            "--quiet",
        ]
    )
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert report["topology"]["grid"] == [3, 3]
    assert report["plan"]["start_region"] == "TILE(0,0)"
    assert report["plan"]["target_region"] == "TILE(1,1)"


def test_one_wrong_array_does_not_break_the_served_array() -> None:
    # The sequence, on a pty, each command a new program, the array never restarted.
    with ServedArray("--array", "3x3", "--duration", "300") as served:
        port = served.port
        wrong = tilenet("discover", "--port", port, "--array", "2x2")
        plain = tilenet("discover", "--port", port)
        far = tilenet("tile", "--port", port, "--tile", "2,2", "state")
        absent = tilenet("tile", "--port", port, "--tile", "9,9", "state")
        dry = tilenet(
            "run",
            "--port",
            port,
            "--array",
            "3x3",
            "--start=-261,261",
            "--target=0,0",
            "--dry-run",
            "--quiet",
        )
        bigger = tilenet(
            "run",
            "--port",
            port,
            "--array",
            "4x4",
            "--start=0,0",
            "--target=0,0",
            "--dry-run",
            "--quiet",
        )
        again = tilenet("discover", "--port", port, "--json")
    assert wrong.returncode == 2
    assert wrong.stderr.count("\n") == 1
    assert "--array 2x2 disagrees with the array: tile (2, 2) answered" in wrong.stderr
    assert plain.returncode == 0, plain.stderr
    assert plain.stdout.startswith("array 3x3, root (0, 0), 9 tile(s) answered")
    assert far.returncode == 0, far.stderr
    assert far.stdout.startswith("tile (2, 2): mode IDLE")
    assert absent.returncode == 2
    assert "there is no tile (9, 9) in this 3x3 array" in absent.stderr
    assert dry.returncode == 0, dry.stderr
    assert dry.stdout.startswith("array: 3×3, 9 tiles answered")
    assert bigger.returncode == 2
    assert "--array 4x4 disagrees with the array: the tiles that answered span 3x3" in bigger.stderr
    assert json.loads(again.stdout)["complete"] is True
    assert "9 of 9 tile(s) closed energised" in served.stderr
