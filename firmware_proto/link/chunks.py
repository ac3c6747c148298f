"""Splitting a received byte stream into delimited chunks (shared by every Link).

Pure and synchronous: transports append what arrived, ``Link.receive`` takes the
next chunk. Because taking is a single synchronous step, a ``receive`` cancelled
while it waits for bytes cannot lose any.
"""

from __future__ import annotations

from firmware_proto.constants import DELIMITER, MAX_FRAME_WIRE_BYTES

__all__ = ["ChunkBuffer"]

_DELIM = bytes([DELIMITER])


class ChunkBuffer:
    """Accumulates received bytes; hands out 0x00-terminated chunks of ≤ ``max_frame`` bytes.

    A run of ``max_frame`` bytes without a delimiter is handed out as it is, so the
    decoder sees (and counts) the oversized frame instead of the buffer growing.
    """

    __slots__ = ("_buf", "_scanned", "max_frame")

    def __init__(self, max_frame: int = MAX_FRAME_WIRE_BYTES) -> None:
        if max_frame < 1:
            raise ValueError(f"max_frame must be ≥ 1 byte, got {max_frame}")
        self.max_frame = max_frame
        self._buf = bytearray()
        # Bytes already searched for a delimiter: many small writes stay O(n).
        self._scanned = 0

    def __len__(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        self._buf += data

    def take(self) -> bytes | None:
        """Return the next chunk, or None if no complete chunk has arrived yet."""
        buf = self._buf
        end = buf.find(_DELIM, self._scanned, self.max_frame)
        if end >= 0:
            cut = end + 1
        elif len(buf) >= self.max_frame:
            cut = self.max_frame
        else:
            self._scanned = len(buf)
            return None
        chunk = bytes(buf[:cut])
        del buf[:cut]
        self._scanned = 0
        return chunk

    def take_pending(self) -> bytes:
        """Remove and return whatever unterminated bytes remain."""
        rest = bytes(self._buf)
        self._buf.clear()
        self._scanned = 0
        return rest

    def clear(self) -> None:
        """Forget everything buffered (a rebooted receiver starts empty)."""
        self._buf.clear()
        self._scanned = 0
