"""Golden vectors: checked both ways, and every single-byte substitution is rejected."""

from __future__ import annotations

from typing import Any

import pytest

import firmware_proto as fp
from firmware_proto.messages import CATALOGUE
from firmware_proto.vectors import load_golden, message_from_vector
from firmware_proto.vectors.generate import build, main, render

GOLDEN = load_golden()


def _id(v: dict[str, Any]) -> str:
    return str(v["name"])


def test_every_type_has_a_golden_frame() -> None:
    assert sorted(v["type"] for v in GOLDEN) == sorted(CATALOGUE)


def test_golden_file_is_current() -> None:
    assert main(["--check"]) == 0
    assert render(build()) == render(GOLDEN)


@pytest.mark.parametrize("vector", GOLDEN, ids=_id)
def test_fields_encode_to_the_golden_frame(vector: dict[str, Any]) -> None:
    assert fp.encode(message_from_vector(vector)).hex() == vector["frame_hex"]


@pytest.mark.parametrize("vector", GOLDEN, ids=_id)
def test_golden_frame_decodes_to_the_fields(vector: dict[str, Any]) -> None:
    (m,) = fp.Decoder().feed(bytes.fromhex(vector["frame_hex"]))
    assert m == message_from_vector(vector)


def test_every_single_byte_substitution_is_rejected() -> None:
    """255 substitutes × every byte (delimiter included) of every golden frame."""
    kinds: dict[str, int] = {}
    trials = 0
    for vector in GOLDEN:
        frame = bytes.fromhex(vector["frame_hex"])
        for pos in range(len(frame)):
            mutated = bytearray(frame)
            for value in range(256):
                if value == frame[pos]:
                    continue
                mutated[pos] = value
                d = fp.Decoder()
                out = d.feed(bytes(mutated))
                trials += 1
                for item in out:
                    assert not isinstance(item, fp.Message), (vector["name"], pos, value)
                    kinds[item.kind] = kinds.get(item.kind, 0) + 1
    assert trials == sum(len(v["frame_hex"]) // 2 for v in GOLDEN) * 255
    # Most substitutions are caught by the CRC; none slips through as a message.
    assert kinds["crc"] > trials // 2


def test_spec_generated_section_is_current() -> None:
    from pathlib import Path

    from firmware_proto.vectors.generate import (
        CONTRACT_BEGIN,
        CONTRACT_END,
        contract_markdown,
        markdown,
        splice,
        update_doc,
    )

    doc = (Path(__file__).parents[1] / "docs" / "protocol.md").read_text(encoding="utf-8")
    assert splice(doc, markdown()) == doc, (
        "run: python -m firmware_proto.vectors.generate --update-doc docs/protocol.md"
    )
    # §7.1, the request/reply table, is generated from the contract declarations too.
    assert splice(doc, contract_markdown(), CONTRACT_BEGIN, CONTRACT_END) == doc
    assert update_doc(doc) == doc
    assert "| 0x16 | Commit | Ack | – | yes | yes | yes |" in doc
    for v in GOLDEN:
        assert v["frame_hex"] in doc
