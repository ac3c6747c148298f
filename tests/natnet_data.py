"""The shared NatNet captures (real Motive traffic), read in place — never copied here.

They live in ``shared/data/natnet`` beside the checkout (``/work/main`` →
``/work/shared``; a worktree ``/work/wt-x`` → ``/work/shared``): the first
ancestor of this repository holding ``shared/data/natnet`` wins, or the
directory ``TILENET_NATNET_DATA`` names. Tests that need them skip when absent.
See that directory's SOURCES.md for where each packet comes from.
"""

from __future__ import annotations

import gzip
import json
import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]


def natnet_data_dir() -> Path | None:
    """The captures' directory, or None when this machine has none."""
    override = os.environ.get("TILENET_NATNET_DATA")
    candidates = [Path(override)] if override else []
    candidates += [parent / "shared" / "data" / "natnet" for parent in REPO.parents]
    for path in candidates:
        if (path / "SOURCES.md").is_file():
            return path
    return None


def require_data() -> Path:
    """The captures' directory; skips the calling test when absent."""
    path = natnet_data_dir()
    if path is None:
        pytest.skip("the shared NatNet captures (shared/data/natnet) are not on this machine")
    return path


@dataclass(frozen=True)
class Capture:
    """One captured datagram: where it came from, its bytes, what it decodes to."""

    source: str
    kind: str
    data: bytes
    expected: dict[str, Any]
    version: tuple[int, int] | None = None
    note: str | None = None


@cache
def motive21() -> tuple[Capture, ...]:
    """The 523 Motive 2.1 (NatNet 3.0) packets, in capture order."""
    out = []
    with gzip.open(require_data() / "motive21_natnet30.jsonl.gz", "rt", encoding="utf-8") as f:
        for line in f:
            rec = json.loads(line)
            out.append(
                Capture(rec["source"], rec["kind"], bytes.fromhex(rec["hex"]), rec["expected"])
            )
    return tuple(out)


def motive21_session() -> tuple[Capture, ...]:
    """The recorded session: traffic.pcapng's 2 server infos and 518 multicast frames."""
    return tuple(c for c in motive21() if "traffic.pcapng" in c.source)


@cache
def motive1x() -> tuple[Capture, ...]:
    """The 9 Motive 1.5/1.7/1.9 (NatNet 2.5/2.7/2.9) packets."""
    data = json.loads((require_data() / "natnet_decode_motive1x.json").read_text("utf-8"))
    return tuple(
        Capture(
            p["source"],
            p["kind"],
            bytes.fromhex(p["hex"]),
            p["expected"],
            tuple(p["natnet_version"]) if "natnet_version" in p else None,
        )
        for p in data["packets"]
    )


@cache
def packed_vectors() -> tuple[Capture, ...]:
    """Frames and server infos from independent packers (natnet_py, the SDK 4.1 layout)."""
    data = json.loads((require_data() / "packed_vectors.json").read_text("utf-8"))
    return tuple(
        Capture(
            v["source"],
            v["kind"],
            bytes.fromhex(v["hex"]),
            v["expected"],
            tuple(v["version"]),
            v.get("note"),
        )
        for v in data["vectors"]
    )


@cache
def sampleclient_frames() -> tuple[dict[str, Any], ...]:
    """What the official NatNet SDK 3.0 SampleClient printed for 251 of the session's frames."""
    data = json.loads((require_data() / "sampleclient_frames.json").read_text("utf-8"))
    return tuple(data["frames"])
