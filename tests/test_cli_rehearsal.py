"""The rehearsal of a lab run without the lab: ``tilenet run`` over a pty against a served
4×4 array whose object is streamed by a simulated Motive — the whole real path, a pseudo-
terminal and NatNet over UDP, in real time (README, "A real array, and a rehearsal").

Slow (a real-time run of tens of seconds): ``make test-slow``.
"""

from __future__ import annotations

import json
import re

import pytest

from tests.cli_served import ServedArray, free_udp_port_pair, tilenet

pytestmark = pytest.mark.slow


def test_run_moves_the_simulated_object_to_the_target_and_leaves_the_tiles_safe() -> None:
    port = free_udp_port_pair()
    with ServedArray(
        "--array", "4x4", "--object", "cube", "--start=-130.5,130.5",
        "--motive-port", str(port), "--duration", "900",
    ) as served:  # fmt: skip
        run = tilenet(
            "run", "--port", served.port, "--tracker", served.tracker, "--object-id", "1",
            "--target", "150.5,-110.5", "--max-time", "240", "--json", "--quiet",
            timeout=400,
        )  # fmt: skip
        after = tilenet("array", "--port", served.port, "state", "--json")
        resume = tilenet("array", "--port", served.port, "resume", "--all")
    assert run.returncode == 0, run.stdout + run.stderr
    outcome = json.loads(run.stdout)
    assert outcome["reached"] is True
    # On the 4×4 these points are TILE(1,1) and TILE(2,2) (a 2×2 assumed would be wrong).
    assert outcome["path"][0] == "TILE(1,1)"
    assert outcome["path"][-1] == "TILE(2,2)"
    states = json.loads(after.stdout)
    assert len(states) == 16
    assert {s["mode"] for s in states} == {"SAFE_HOLD"}
    assert all("WATCHDOG_LATCHED" in s["faults"] for s in states)
    assert resume.stdout.strip() == "resume: 16 of 16 tile(s) acknowledged"
    # The served array saw the object there too: where the physics left it.
    last = re.search(r"cube last at \((-?[\d.]+), (-?[\d.]+)\) mm", served.stderr)
    assert last is not None, served.stderr
    x, y = float(last.group(1)), float(last.group(2))
    assert (x - 150.5) ** 2 + (y + 110.5) ** 2 < 25.0**2
    print(
        f"rehearsal: reached in {outcome['time_s']:.1f} s, {outcome['ticks']} ticks, "
        f"path {' → '.join(outcome['path'])}; object at ({x:.1f}, {y:.1f}) mm; "
        f"tiles {sorted({s['mode'] for s in states})}"
    )
