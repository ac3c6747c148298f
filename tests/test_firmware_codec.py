"""The C codec against the Python one: golden frames, substitutions, random messages both
ways, the generated header's freshness, and a short sanitizer fuzz run."""

from __future__ import annotations

import random
import subprocess

import pytest
from firmware_build import FIRMWARE, build, run_lines
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from protocol_strategies import message_strategy

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.addresses import HOST
from firmware_proto.codec import encode
from firmware_proto.codegen.__main__ import main as codegen_main
from firmware_proto.conformance.frames import header_for, raw_frame
from firmware_proto.messages import CATALOGUE, SCHEMA_FINGERPRINT
from firmware_proto.vectors import load_golden

GOLDEN = load_golden()


def test_generated_c_files_are_current() -> None:
    assert codegen_main(["c", "--check"]) == 0


def test_generated_header_states_the_catalogue() -> None:
    text = (FIRMWARE / "core" / "generated" / "tn_catalogue.h").read_text(encoding="utf-8")
    assert f"#define TN_SCHEMA_FINGERPRINT 0x{SCHEMA_FINGERPRINT:08X}u" in text
    assert f"#define TN_N_TYPES {len(CATALOGUE)}u" in text
    assert "#define TN_TYPE_SET_POSE 0x10u" in text


def test_every_golden_frame_decodes_and_reencodes_byte_for_byte() -> None:
    tool = build("codec-tool") / "codec_tool"
    out = run_lines(tool, [f"D {v['frame_hex']}" for v in GOLDEN])
    assert out == [f"OK {v['frame_hex']}" for v in GOLDEN]


def test_every_single_byte_substitution_is_rejected_by_c() -> None:
    tool = build("codec-tool") / "codec_tool"
    out = run_lines(tool, [f"S {v['frame_hex']}" for v in GOLDEN])
    for vector, line in zip(GOLDEN, out, strict=True):
        _, accepted, tried = line.split()
        assert int(tried) == len(vector["frame_hex"]) // 2 * 255, vector["name"]
        assert int(accepted) == 0, vector["name"]


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(message_strategy(), min_size=60, max_size=60))
def test_random_python_messages_decode_in_c_to_the_same_bytes(batch: list[fp.Message]) -> None:
    """Hypothesis-drawn messages of every type, encoded by Python, re-encoded by C."""
    tool = build("codec-tool") / "codec_tool"
    frames = [encode(m) for m in batch]
    out = run_lines(tool, [f"D {f.hex()}" for f in frames])
    assert out == [f"OK {f.hex()}" for f in frames]


def test_random_c_messages_decode_in_python_to_the_same_bytes() -> None:
    tool = build("codec-tool") / "codec_tool"
    lines = run_lines(tool, [f"R 12345 {len(CATALOGUE) * 60}"])
    assert len(lines) == len(CATALOGUE) * 60
    kinds = set()
    for line in lines:
        frame = bytes.fromhex(line)
        (msg,) = fp.Decoder().feed(frame)
        assert isinstance(msg, fp.Message), (line, msg)
        assert encode(msg) == frame
        kinds.add(msg.type)
    assert kinds == set(CATALOGUE)


def test_c_rejects_what_python_rejects_and_names_the_same_kind() -> None:
    """Header-level verdicts agree on mutated golden frames (bad_body may differ only
    where Python tolerates a non-canonical body, which C refuses by design)."""
    tool = build("codec-tool") / "codec_tool"
    rng = random.Random(7)
    frames: list[bytes] = []
    for _ in range(3000):
        mutated = bytearray(bytes.fromhex(rng.choice(GOLDEN)["frame_hex"]))
        for _ in range(rng.randint(1, 3)):
            mutated[rng.randrange(len(mutated) - 1)] = rng.randrange(1, 256)
        frames.append(bytes(mutated))
    out = run_lines(tool, [f"D {f.hex()}" for f in frames])
    for frame, line in zip(frames, out, strict=True):
        decoded = fp.Decoder().feed(frame)
        py = decoded[0] if decoded else None
        if line.startswith("OK"):
            assert isinstance(py, fp.Message)
            assert line == f"OK {encode(py).hex()}"
            # the same bytes, or a longer uint width than needed (re-encoded shortest)
            assert encode(py) == frame or len(encode(py)) < len(frame), frame.hex()
        elif isinstance(py, fp.Message):
            assert line == "ERR bad_body", (frame.hex(), line)
            assert encode(py) != frame
        else:
            assert py is not None
            assert line == f"ERR {py.kind}", (frame.hex(), line, py)


def _fuzz(inputs: int, seed: int) -> str:
    tool = build("fuzz") / "fuzz_decoder"
    proc = subprocess.run(
        [str(tool), str(inputs), str(seed), *(v["frame_hex"] for v in GOLDEN)],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _fuzz_counts(summary: str) -> dict[str, int]:
    return {k: int(v) for k, v in (kv.split("=") for kv in summary.split()[1:])}


#: Ping(nonce = 5) bodies: every integer width of the canonical set (§6.1) is read, and
#: re-encoded in its shortest form; uint64 and array16, outside the set, are bad_body in C
#: although the tolerant host reads them.
_WIDTHS = [
    b"\x91\x05",
    b"\x91\xcc\x05",
    b"\x91\xcd\x00\x05",
    b"\x91\xce\x00\x00\x00\x05",
    b"\x91\xd0\x05",
    b"\x91\xd2\x00\x00\x00\x05",
]
_OUTSIDE = [b"\x91\xcf" + bytes(7) + b"\x05", b"\xdc\x00\x01\x05"]


def test_c_reads_every_integer_width_and_re_encodes_the_shortest() -> None:
    tool = build("codec-tool") / "codec_tool"
    template = fp.Message(m.Ping(0), seq=9, src=HOST, dst=0x0102)
    frames = [raw_frame(header_for(template), body) for body in [*_WIDTHS, *_OUTSIDE]]
    out = run_lines(tool, [f"D {f.hex()}" for f in frames])
    shortest = encode(fp.Message(m.Ping(5), seq=9, src=HOST, dst=0x0102))
    assert out[: len(_WIDTHS)] == [f"OK {shortest.hex()}"] * len(_WIDTHS)
    assert out[len(_WIDTHS) :] == ["ERR bad_body"] * len(_OUTSIDE)
    for frame in frames:  # the host stays tolerant (§6.1)
        (msg,) = fp.Decoder().feed(frame)
        assert isinstance(msg, fp.Message)
        assert msg.body == m.Ping(5)


def test_c_decoder_fuzz_smoke_under_sanitizers() -> None:
    counts = _fuzz(20_000, 1)
    got = _fuzz_counts(counts)
    assert got["inputs"] == 20_000
    # Both paths are exercised: frames accepted, and every stage rejecting some.
    assert got["accepted"] > 100
    assert got["crc"] > 100
    assert got["bad_body"] > 100
    assert got["too_long"] > 100


@pytest.mark.slow
def test_c_decoder_fuzz_one_million_inputs_under_sanitizers() -> None:
    got = _fuzz_counts(_fuzz(1_000_000, 2))
    assert got["inputs"] == 1_000_000
    assert got["accepted"] > 1000
