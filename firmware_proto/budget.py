"""Link budget: frames per second of each message kind a link carries.

Computed from real encoded sizes (:func:`firmware_proto.encode` of the
examples), so the numbers in docs/protocol.md and the stream-rate caps the
agents apply cannot drift from the codec.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_proto.codec import encode
from firmware_proto.constants import BITS_PER_BYTE_8N1, DEFAULT_BAUD
from firmware_proto.examples import examples
from firmware_proto.messages import Message, StateReport

__all__ = [
    "UNKNOWN_ARRAY_TILES",
    "BudgetLine",
    "frames_per_second",
    "granted_stream_rate_hz",
    "link_budget",
    "max_stream_rate_hz",
    "wire_bytes",
]


@dataclass(frozen=True, slots=True)
class BudgetLine:
    """One row of the link budget: ``wire_bytes`` per frame, ``wire_time_us`` at
    the baud, ``frames_per_s`` a saturated link carries."""

    name: str
    type_id: int
    wire_bytes: int
    wire_time_us: float
    frames_per_s: float


def wire_bytes(message: Message) -> int:
    """Bytes ``message`` occupies on the wire (COBS and delimiter included)."""
    return len(encode(message))


def frames_per_second(nbytes: int, baud: float = DEFAULT_BAUD) -> float:
    """Frames of ``nbytes`` wire bytes per second on a saturated 8N1 link."""
    return baud / (nbytes * BITS_PER_BYTE_8N1)


def link_budget(baud: float = DEFAULT_BAUD) -> list[BudgetLine]:
    """The budget for every message type (example sizes), in type-id order."""
    out = []
    for m in examples():
        n = wire_bytes(m)
        out.append(
            BudgetLine(
                type(m.body).__name__,
                m.type,
                n,
                n * BITS_PER_BYTE_8N1 * 1e6 / baud,
                frames_per_second(n, baud),
            )
        )
    return out


#: Array size a tile assumes for its stream cap when enumeration gave none (§1.3).
UNKNOWN_ARRAY_TILES = 1024

_STATE_BYTES: int | None = None


def _state_bytes() -> int:
    global _STATE_BYTES
    if _STATE_BYTES is None:
        _STATE_BYTES = next(wire_bytes(m) for m in examples() if isinstance(m.body, StateReport))
    return _STATE_BYTES


def max_stream_rate_hz(n_tiles: int, baud: float = DEFAULT_BAUD, share: float = 0.5) -> float:
    """Highest StateReport rate per tile when ``n_tiles`` stream through one link.

    Every report travels the root's link to the host, so the root link carries
    n_tiles × rate reports; ``share`` (default half) leaves the rest for commands
    and replies. Uses the worst-case StateReport size.
    """
    if n_tiles < 1 or not 0 < share <= 1:
        raise ValueError(f"n_tiles ≥ 1 and 0 < share ≤ 1 required, got {n_tiles}, {share}")
    return share * frames_per_second(_state_bytes(), baud) / n_tiles


def granted_stream_rate_hz(
    requested_hz: float, rows: int, cols: int, baud: float = DEFAULT_BAUD
) -> float:
    """The StreamState rate a tile grants, Hz (docs/protocol.md §1.3): the request,
    capped by :func:`max_stream_rate_hz` for the rows × cols it was told at
    enumeration (0 × 0: :data:`UNKNOWN_ARRAY_TILES`) at its LINK_BAUD."""
    n_tiles = rows * cols or UNKNOWN_ARRAY_TILES
    return min(max(0.0, requested_hz), max_stream_rate_hz(n_tiles, baud))
