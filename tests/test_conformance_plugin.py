"""The pytest plugin: loaded by its pytest11 entry point, inert without --tile-port, runs the cases.

Each test runs a real ``pytest`` in a subprocess from an empty folder, so what is
checked is exactly what a firmware engineer gets from ``pip install`` + the command.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from firmware_proto.conformance.runner import all_cases

CONFTEST_CRC_BLIND = """
from typing import Any
from firmware_proto.link import Link, register_scheme
from sim.link_scheme import parse_sim_url
from sim.virtual_array import VirtualArrayConfig, open_sim_array_link
from tilenet.agent import AgentFaults


async def _factory(url: str, **options: Any) -> Link:
    spec = parse_sim_url(url.replace("crcblind://", "sim://"))
    config = VirtualArrayConfig(all_faults=AgentFaults(accept_bad_crc=True))
    return await open_sim_array_link(spec, config=config)


register_scheme("crcblind", _factory, replace=True)
"""


def pytest_run(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-W", "ignore", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_plugin_is_inert_without_tile_port(tmp_path: Path) -> None:
    (tmp_path / "test_own.py").write_text("def test_mine():\n    assert True\n")
    done = pytest_run(tmp_path, "-q", "-p", "firmware_proto.conformance")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 passed" in done.stdout
    assert "tile-conformance" not in done.stdout


def test_plugin_options_are_registered_once_via_entry_point_and_p(tmp_path: Path) -> None:
    # -p with the entry point's own name must not register the plugin a second time.
    done = pytest_run(tmp_path, "-p", "firmware_proto.conformance", "--help")
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("--tile-port=URL") == 1
    assert "--tile-timeout" in done.stdout
    assert "--tile-baud" in done.stdout


def test_plugin_runs_the_cases_against_sim(tmp_path: Path) -> None:
    done = pytest_run(
        tmp_path,
        "-p",
        "firmware_proto.conformance",
        "--tile-port",
        "sim://1x1",
        "-v",
        "-k",
        "framing or forwarding",
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "tile conformance: sim://1x1 in virtual time" in done.stdout
    assert "tile-conformance::framing.bad_crc PASSED" in done.stdout
    chosen = [c for c in all_cases() if "framing" in c.id or "forwarding" in c.id]
    skipped = sum(c.multi_tile for c in chosen)  # on a 1×1
    assert (len(chosen), skipped) == (11, 5)  # 5 framing, 6 forwarding (5 multi-tile)
    deselected = len(all_cases()) - len(chosen)
    assert f"{len(chosen) - skipped} passed, {skipped} skipped, {deselected} deselected" in (
        done.stdout
    )


def test_plugin_reports_a_failing_case_with_its_clause(tmp_path: Path) -> None:
    (tmp_path / "conftest.py").write_text(CONFTEST_CRC_BLIND)
    done = pytest_run(
        tmp_path,
        "-p",
        "firmware_proto.conformance",
        "--tile-port",
        "crcblind://1x1",
        "-k",
        "framing",
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "1 failed, 4 passed" in done.stdout
    assert "FAILED tile-conformance::framing.bad_crc" in done.stdout
    assert "FAIL §" in done.stdout
    assert "reply to a bad-CRC frame: expected none" in done.stdout


def test_importing_the_plugin_is_cheap() -> None:
    code = (
        "import sys, firmware_proto.conformance\n"
        "print('pytest' in sys.modules, 'firmware_proto.conformance.cases' in sys.modules,"
        " 'firmware_proto.session' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.split() == ["False", "False", "False"]
