"""``tilenet conformance``: one line per case with its clause, exit codes, JUnit XML."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from apps.cli import main
from firmware_proto.conformance.runner import all_cases
from firmware_proto.link import Link, register_scheme
from firmware_proto.link.registry import _registered
from sim.link_scheme import parse_sim_url
from sim.virtual_array import VirtualArrayConfig, open_sim_array_link
from tilenet.agent import AgentFaults


@pytest.fixture
def crc_blind_scheme() -> Iterator[str]:
    """A ``crcblind://RxC`` scheme: a virtual array whose agents accept bad CRCs."""

    async def factory(url: str, **options: Any) -> Link:
        spec = parse_sim_url(url.replace("crcblind://", "sim://"))
        config = VirtualArrayConfig(all_faults=AgentFaults(accept_bad_crc=True))
        return await open_sim_array_link(spec, config=config)

    register_scheme("crcblind", factory)
    yield "crcblind://1x1"
    _registered.pop("crcblind", None)


def test_passing_run_prints_a_line_per_case_and_writes_junit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junit = tmp_path / "out" / "conformance.xml"
    code = main(["conformance", "--port", "sim://1x1", "--junit", str(junit)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "sim://1x1 (virtual time)" in out
    lines = [line for line in out.splitlines() if line[:4] in ("PASS", "FAIL", "SKIP", "ERRO")]
    n_cases = len(all_cases())
    assert len(lines) == n_cases
    bad_crc = next(line for line in lines if "framing.bad_crc" in line)
    assert bad_crc.startswith("PASS")
    assert "§" in bad_crc
    n_multi = sum(c.multi_tile for c in all_cases())
    assert n_multi == 6
    assert sum(line.startswith("SKIP") for line in lines) == n_multi  # multi-tile cases on 1×1
    assert f"{n_cases - n_multi} passed, 0 failed, 0 errors, {n_multi} skipped on a 1×1" in out
    root = ET.parse(junit).getroot()
    assert root.tag == "testsuite"
    assert root.get("tests") == str(n_cases)
    assert root.get("failures") == "0"
    assert root.get("skipped") == str(n_multi)
    case = root.find("testcase[@name='framing.bad_crc']")
    assert case is not None
    clause = case.find("properties/property[@name='clause']")
    assert clause is not None
    assert clause.get("value", "").startswith("§")


def test_failing_endpoint_exits_1_and_names_the_case(
    crc_blind_scheme: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junit = tmp_path / "c.xml"
    code = main(
        ["conformance", "--port", crc_blind_scheme, "-k", "framing.*", "--junit", str(junit)]
    )
    out = capsys.readouterr().out
    assert code == 1, out
    fail = [line for line in out.splitlines() if line.startswith("FAIL")]
    assert len(fail) == 1
    assert "framing.bad_crc" in fail[0]
    assert "reply to a bad-CRC frame: expected none" in out
    failure = ET.parse(junit).getroot().find("testcase[@name='framing.bad_crc']/failure")
    assert failure is not None


def test_list_and_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["conformance", "--list"]) == 0
    listing = capsys.readouterr().out
    assert "framing.bad_crc" in listing
    assert "(multi-tile)" in listing
    for argv, message in (
        (["conformance"], "--port URL is required"),
        (["conformance", "--port", "sim://1x1", "-k", "nothing-matches"], "no case matches"),
        (["conformance", "--port", "sim://1x1", "--root", "a,b"], "--root"),
        (["conformance", "--port", "sim://1x1", "--grid", "4by4"], "--grid"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert message in capsys.readouterr().err


def test_unopenable_port_is_one_line_and_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    # Issue 12: one line saying the port cannot be opened, with the link error's exit
    # code (3, apps.exit_codes), not one ERROR line per case repeating it.
    assert main(["conformance", "--port", "/dev/tilenet-missing"]) == 3
    out, err = capsys.readouterr()
    assert "ERROR" not in out
    assert err.count("\n") == 1
    assert err.startswith("tilenet conformance: error: cannot open /dev/tilenet-missing")


def test_runner_works_without_pytest() -> None:
    code = (
        "import sys; sys.modules['pytest'] = None\n"  # any `import pytest` now fails
        "from apps.cli import main\n"
        "sys.exit(main(['conformance', '--port', 'sim://1x1', '-k', 'messages.*']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "messages.ping" in done.stdout
