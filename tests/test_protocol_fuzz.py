"""The fuzz harness runs (briefly) and its contract check catches a broken decoder."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

import firmware_proto as fp
from firmware_proto.vectors import load_golden

HARNESS = Path(__file__).parents[1] / "fuzz" / "fuzz_decoder.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_decoder", HARNESS)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_harness_accepts_golden_frames_and_noise() -> None:
    fuzz = _load()
    for v in load_golden():
        fuzz.check_input(b"\x03" + bytes.fromhex(v["frame_hex"]))
    assert fuzz.run_hypothesis(200) == 0


def test_harness_flags_a_decoder_that_returns_junk(monkeypatch: pytest.MonkeyPatch) -> None:
    fuzz = _load()
    monkeypatch.setattr(fp.Decoder, "feed", lambda self, data: ["junk"])
    with pytest.raises(AssertionError, match="decoder returned str"):
        fuzz.check_input(b"\x01\x00")


def test_seed_corpus(tmp_path: Path) -> None:
    fuzz = _load()
    assert fuzz.seed_corpus(tmp_path) == 0
    assert len(list(tmp_path.iterdir())) == len(load_golden())
