"""A bounds-checked cursor over one NatNet payload (sans-I/O).

Every read checks the bytes left first and raises
:class:`~tilenet.tracking.errors.NatNetParseError` naming the section and the
packet offset (header included); counts are checked against what is left
before anything is allocated, so a forged count of 2³¹ costs nothing.
"""

from __future__ import annotations

import struct
from typing import Any

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_types import Vec3

__all__ = ["PacketReader"]

_I32 = struct.Struct("<i")
_VEC3 = struct.Struct("<3f")


class PacketReader:
    """Reads ``buf[pos:end]`` in order; ``pos`` is the next byte to read."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: bytes, pos: int, end: int) -> None:
        self.buf = buf
        self.pos = pos
        self.end = end

    @property
    def left(self) -> int:
        """Bytes not yet read."""
        return self.end - self.pos

    def take(self, n: int, section: str) -> int:
        """Claim ``n`` bytes; returns where they start."""
        if self.end - self.pos < n:
            raise NatNetParseError(section, self.pos, f"{n} more bytes", f"{self.left} left")
        at = self.pos
        self.pos += n
        return at

    def unpack(self, st: struct.Struct, section: str) -> tuple[Any, ...]:
        return st.unpack_from(self.buf, self.take(st.size, section))

    def i32(self, section: str) -> int:
        return int(_I32.unpack_from(self.buf, self.take(4, section))[0])

    def count(self, section: str, min_item: int) -> int:
        """An i32 item count, refused unless ``count × min_item`` bytes are left."""
        at = self.pos
        n = self.i32(section + " count")
        if n < 0 or n * min_item > self.left:
            raise NatNetParseError(
                section + " count",
                at,
                f"0 ≤ count ≤ {self.left // max(min_item, 1)} "
                f"(items of ≥ {min_item} bytes in what is left)",
                n,
            )
        return n

    def vec3(self, section: str) -> Vec3:
        x, y, z = _VEC3.unpack_from(self.buf, self.take(12, section))
        return (float(x), float(y), float(z))

    def array(self, fmt: str, n: int, section: str) -> tuple[Any, ...]:
        """``n`` items of one struct code (``"f"``, ``"i"``)."""
        fmt_n = f"<{n}{fmt}"
        return struct.unpack_from(fmt_n, self.buf, self.take(struct.calcsize(fmt_n), section))

    def cstring(self, section: str) -> str:
        """A NUL-terminated name, decoded as UTF-8 with replacement."""
        at = self.pos
        nul = self.buf.find(b"\x00", at, self.end)
        if nul < 0:
            raise NatNetParseError(section, at, "a NUL-terminated name", "no NUL before the end")
        self.pos = nul + 1
        return self.buf[at:nul].decode("utf-8", errors="replace")

    def expect_end(self, section: str) -> None:
        """Refuse bytes left over: a wrong version or a corrupt count, not padding."""
        if self.pos != self.end:
            raise NatNetParseError(
                section, self.pos, "the end of the payload", f"{self.left} more bytes"
            )
