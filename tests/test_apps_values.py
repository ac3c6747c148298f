"""The file-path argument types of :mod:`apps.values`: each refusal is one line that says
what is wrong with the path."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pytest

from apps.values import creatable_output_file, output_file


def test_output_file_wants_an_existing_writable_folder(tmp_path: Path) -> None:
    assert output_file(str(tmp_path / "out.json")) == tmp_path / "out.json"
    with pytest.raises(argparse.ArgumentTypeError, match="is a folder, not a file"):
        output_file(str(tmp_path))
    with pytest.raises(argparse.ArgumentTypeError, match="does not exist"):
        output_file(str(tmp_path / "no" / "out.json"))


def test_creatable_output_file_accepts_missing_folders(tmp_path: Path) -> None:
    deep = tmp_path / "a" / "b" / "out.json"
    assert creatable_output_file(str(deep)) == deep
    with pytest.raises(argparse.ArgumentTypeError, match="is a folder, not a file"):
        creatable_output_file(str(tmp_path))
    (tmp_path / "plain").write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="is a file, not a folder"):
        creatable_output_file(str(tmp_path / "plain" / "out.json"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_folder_is_refused(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for check in (output_file, creatable_output_file):
            with pytest.raises(argparse.ArgumentTypeError, match="cannot write in folder"):
                check(str(ro / "out.json"))
    finally:
        ro.chmod(0o700)
