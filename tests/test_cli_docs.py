"""Help and documentation as a newcomer reads them: every ``--help`` is plain text and ends
with the exit codes, docs/cli.md has the one table ``apps.exit_codes`` declares and every
subcommand, and the README's pytest form of the conformance suite runs only the suite."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from apps import exit_codes
from apps.cli import build_parser
from firmware_proto.conformance import cases as _cases  # noqa: F401  (registers the cases)
from firmware_proto.conformance.case import CASES

REPO = Path(__file__).resolve().parents[1]


def _leaf_parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """(``"sim serve"``, its parser) for every subcommand that runs something."""

    def walk(
        parser: argparse.ArgumentParser, path: list[str]
    ) -> Iterator[tuple[str, argparse.ArgumentParser]]:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if path and (not subs or "command_name" in parser._defaults):
            yield " ".join(path), parser
        for action in subs:
            for name, sub in action.choices.items():
                if path and path[0] in ("tile", "array"):
                    continue  # their actions share the parent's help
                yield from walk(sub, [*path, name])

    yield from walk(build_parser(), [])


LEAVES = dict(_leaf_parsers())
_MARKUP = re.compile(
    r"``|:(?:func|class|meth|mod|data|attr):`|SIM_COMMANDS|register\(|::\s*$", re.M
)


def test_every_subcommand_is_found() -> None:
    assert set(LEAVES) >= {
        "workspace",
        "discover",
        "tile",
        "array",
        "sim",
        "sim serve",
        "sim run",
        "run",
        "calibrate",
        "conformance",
    }


@pytest.mark.parametrize("name", sorted(LEAVES))
def test_help_is_plain_text_with_the_exit_codes(name: str) -> None:
    text = LEAVES[name].format_help()
    assert _MARKUP.search(text) is None, f"reStructuredText or internals in {name} --help"
    if name == "sim":
        return  # a group: its subcommands have the table
    assert "exit status (the same table for every tilenet command, docs/cli.md):" in text
    codes = re.findall(r"^\s+(\d+)\s{2}", text.split("exit status", 1)[1], re.M)
    assert codes[:1] == ["0"]
    assert "2" in codes
    assert all(int(c) in _table_codes() for c in codes)


def _table_codes() -> set[int]:
    return {v for k, v in vars(exit_codes).items() if k.startswith("EXIT_")}


def test_docs_cli_md_has_the_one_table_and_every_subcommand() -> None:
    doc = (REPO / "docs" / "cli.md").read_text()
    table = doc.split("## Exit codes", 1)[1].split("\n## ", 1)[0]
    rows = {int(m.group(1)) for m in re.finditer(r"^\| (\d+) \|", table, re.M)}
    assert rows == _table_codes()
    for name in LEAVES:
        if name != "sim":
            assert f"## `tilenet {name}`" in doc, name


def test_the_readme_says_how_to_get_the_program() -> None:
    readme = (REPO / "README.md").read_text()
    assert "source .venv/bin/activate" in readme
    assert ".venv/bin/tilenet" in readme
    assert "--tile-port=/dev/ttyACM0 --pyargs firmware_proto.conformance" in readme
    assert '"$(tilenet sim serve' not in readme  # the form that blocks


def test_the_readme_pytest_form_runs_only_the_conformance_suite() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "--tile-port=sim://2x2", "--pyargs",
         "firmware_proto.conformance", "-q", "--co"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    items = [ln for ln in done.stdout.splitlines() if "::" in ln]
    assert items
    assert all(ln.startswith("tile-conformance::") for ln in items), items[:5]
    assert len(items) == len(CASES)  # every case, and nothing else
