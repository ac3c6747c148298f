"""Generate (or ``--check``) the golden vectors; ``--markdown`` prints the spec tables.

Usage::

    python -m firmware_proto.vectors.generate            # rewrite golden.json
    python -m firmware_proto.vectors.generate --check    # exit 1 if golden.json is stale
    python -m firmware_proto.vectors.generate --markdown # catalogue + golden tables (§14)
    python -m firmware_proto.vectors.generate --update-doc docs/protocol.md
"""

from __future__ import annotations

import argparse
import enum
import inspect
import json
import re
import sys
from pathlib import Path
from typing import Any

from firmware_proto.budget import link_budget
from firmware_proto.codec import CRC_CHECK_VALUE, encode
from firmware_proto.contract import LINK_LOCAL, REPLY, requests
from firmware_proto.enums import Capability, Fault, NackCode
from firmware_proto.examples import examples
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import CATALOGUE, SCHEMA_FINGERPRINT, SCHEMA_TAGS
from firmware_proto.vectors import GOLDEN_FILE, vector_from_message

__all__ = [
    "BEGIN",
    "CONTRACT_BEGIN",
    "CONTRACT_END",
    "END",
    "build",
    "contract_markdown",
    "main",
    "markdown",
    "splice",
    "update_doc",
]

_REGEN = "python -m firmware_proto.vectors.generate"
GOLDEN_PATH = Path(__file__).with_name(GOLDEN_FILE)


def build() -> list[dict[str, Any]]:
    """The vectors for the current catalogue and examples."""
    return [vector_from_message(m, encode(m)) for m in examples()]


def render(vectors: list[dict[str, Any]]) -> str:
    """The canonical file text (one vector per line block, stable key order)."""
    return json.dumps(vectors, indent=1, ensure_ascii=False) + "\n"


def markdown() -> str:
    """Markdown for docs/protocol.md: catalogue, golden frames, link budget."""
    lines = [
        f"Protocol version {PROTOCOL_VERSION}, schema fingerprint "
        f"`0x{SCHEMA_FINGERPRINT:08X}`, CRC-32 check value `0x{CRC_CHECK_VALUE:08X}`.",
        "",
        "### 14.1 Catalogue",
        "",
    ]
    for t in sorted(CATALOGUE):
        cls = CATALOGUE[t]
        doc = inspect.cleandoc(cls.__doc__ or "")
        lines.append(f"#### 0x{t:02X} {cls.__name__} (schema tag 0x{SCHEMA_TAGS[t]:02X})")
        lines.append("")
        lines.append(doc)
        lines.append("")
        if cls.FIELDS:
            lines.append("| # | field | type | unit | range | meaning |")
            lines.append("|---|---|---|---|---|---|")
            for i, f in enumerate(cls.FIELDS):
                lines.append(
                    f"| {i} | `{f.name}` | {f.kind} | {f.unit or '–'} | {f.range_text() or '–'} "
                    f"| {f.doc} |"
                )
        else:
            lines.append("Body: empty array (`90`).")
        lines.append("")
    lines += ["### 14.2 Golden frames", "", "| message | wire bytes | frame (hex) |"]
    lines.append("|---|---|---|")
    for v in build():
        lines.append(f"| {v['name']} | {len(v['frame_hex']) // 2} | `{v['frame_hex']}` |")
    lines += ["", "### 14.3 Link budget at 1 Mbaud 8N1", ""]
    lines += ["| message | wire bytes | wire time (µs) | frames/s |", "|---|---|---|---|"]
    for b in link_budget():
        lines.append(f"| {b.name} | {b.wire_bytes} | {b.wire_time_us:.0f} | {b.frames_per_s:.0f} |")
    lines += ["", "### 14.4 Bit values and codes", ""]
    lines += codes_markdown()
    return "\n".join(lines) + "\n"


def _member_docs(cls: type[enum.Enum]) -> dict[str, str]:
    """``NAME = value  #: doc`` comments of an enum's source, by member name."""
    pattern = re.compile(r"^\s+([A-Z_]+) = [^#]+#: (.*)$")
    out: dict[str, str] = {}
    for line in inspect.getsource(cls).splitlines():
        match = pattern.match(line)
        if match:
            out[match.group(1)] = match.group(2).strip()
    return out


def codes_markdown() -> list[str]:
    """Fault and Capability bit values and Nack codes (with their ``detail``), from
    :mod:`firmware_proto.enums`, where each is declared once."""
    lines: list[str] = []
    for cls, what in (
        (Fault, "StateReport.faults bits"),
        (Capability, "Info.capabilities bits"),
        (NackCode, "Nack.code values"),
    ):
        docs = _member_docs(cls)
        lines += [f"{cls.__name__} ({what}):", "", "| value | name | meaning |", "|---|---|---|"]
        for member in cls:
            if member.value == 0 and cls is not NackCode:
                continue
            value = f"0x{member.value:02X}" if cls is not NackCode else str(member.value)
            name = str(member.name)
            lines.append(f"| {value} | `{name}` | {docs.get(name, '–')} |")
        lines.append("")
    lines.append(
        "Bits not listed MUST be sent 0 and ignored on receipt; a code not listed is "
        "treated as INTERNAL."
    )
    return lines


def _yes(flag: bool) -> str:
    return "yes" if flag else "–"


def contract_markdown() -> str:
    """Markdown for docs/protocol.md §7.1: every request's contract, from its declaration."""
    lines = [
        "| type | request | success reply | query | motion | de-duplicated | broadcast |",
        "|---|---|---|---|---|---|---|",
    ]
    for cls in requests():
        c = cls.CONTRACT
        reply = "Ack" if c.reply is None else c.reply.__name__
        lines.append(
            f"| 0x{cls.TYPE:02X} | {cls.__name__} | {reply} | {_yes(c.query)} "
            f"| {_yes(c.motion)} | {_yes(c.dedup)} | {_yes(c.broadcast)} |"
        )
    replies = [cls.__name__ for cls in CATALOGUE.values() if cls.CONTRACT == REPLY]
    chatter = [cls.__name__ for cls in CATALOGUE.values() if cls.CONTRACT == LINK_LOCAL]
    lines += [
        "",
        f"Replies and reports (never executed, never answered): {', '.join(replies)}.",
        "",
        f"Link-local chatter (never answered, not de-duplicated): {', '.join(chatter)}.",
    ]
    return "\n".join(lines) + "\n"


BEGIN = "<!-- BEGIN GENERATED: python -m firmware_proto.vectors.generate --update-doc -->"
END = "<!-- END GENERATED -->"
CONTRACT_BEGIN = (
    "<!-- BEGIN GENERATED §7.1: python -m firmware_proto.vectors.generate --update-doc -->"
)
CONTRACT_END = "<!-- END GENERATED §7.1 -->"


def splice(doc: str, generated: str, begin: str = BEGIN, end: str = END) -> str:
    """``doc`` with the text between ``begin`` and ``end`` replaced by ``generated``."""
    head, sep, rest = doc.partition(begin)
    if not sep or end not in rest:
        raise ValueError(f"document has no generated-section markers {begin!r} … {end!r}")
    _, _, tail = rest.partition(end)
    return f"{head}{begin}\n{generated}{end}{tail}"


def update_doc(doc: str) -> str:
    """``doc`` (docs/protocol.md) with both generated sections, §7.1 and §14, regenerated."""
    doc = splice(doc, contract_markdown(), CONTRACT_BEGIN, CONTRACT_END)
    return splice(doc, markdown())


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="fail if golden.json differs")
    p.add_argument("--markdown", action="store_true", help="print spec tables to stdout")
    p.add_argument("--out", type=Path, default=GOLDEN_PATH, help="vector file path")
    p.add_argument(
        "--update-doc",
        type=Path,
        metavar="MD",
        help="replace the generated section of MD (e.g. docs/protocol.md) between its markers",
    )
    args = p.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown())
        return 0
    if args.update_doc:
        text = args.update_doc.read_text(encoding="utf-8")
        args.update_doc.write_text(update_doc(text), encoding="utf-8")
        return 0
    text = render(build())
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        if current != text:
            sys.stderr.write(
                f"{args.out} is stale: run python -m firmware_proto.vectors.generate\n"
            )
            return 1
        return 0
    args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
