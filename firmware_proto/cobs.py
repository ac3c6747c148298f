"""Consistent Overhead Byte Stuffing (Cheshire & Baker 1999), canonical form.

Our own ~30 lines rather than the ``cobs`` package: the core must stay small,
dependency-free and easy to port to firmware, and for frames < 254 bytes the
encoder is one ``split`` plus one join. Overhead: 1 byte per started 254 bytes.
"""

from __future__ import annotations

from firmware_proto.errors import CobsError

__all__ = ["cobs_decode", "cobs_encode", "cobs_max_encoded_len"]


def cobs_max_encoded_len(n: int) -> int:
    """Largest COBS encoding of ``n`` bytes (delimiter not included)."""
    return n + n // 254 + 1


_CODE = [bytes([i]) for i in range(256)]


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data``; the result contains no 0x00 byte."""
    segments = data.split(b"\x00")
    if len(data) < 254:
        # No segment can reach 254 bytes: one code byte per segment.
        code = _CODE
        return b"".join([code[len(s) + 1] + s for s in segments])
    out = bytearray()
    last = len(segments) - 1
    for i, seg in enumerate(segments):
        while len(seg) >= 254:
            out.append(0xFF)
            out += seg[:254]
            seg = seg[254:]
            if not seg and i == last:
                # Canonical form: a final full block needs no trailing code byte.
                return bytes(out)
        out.append(len(seg) + 1)
        out += seg
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS block (no delimiter). Raises :class:`CobsError`."""
    n = len(data)
    if n == 0:
        raise CobsError("empty COBS block", data)
    if 0 in data:
        raise CobsError(f"0x00 inside the block at offset {data.index(0)}", data)
    # Every code byte after the first becomes the 0x00 it stands for, then the
    # first code byte is dropped. A 0xFF code (no implied zero) takes the general
    # path; frames shorter than 254 bytes never contain one.
    out = bytearray(data)
    i = 0
    code = out[0]
    while True:
        if code == 0xFF:
            return _cobs_decode_general(data)
        j = i + code
        if j >= n:
            if j > n:
                raise CobsError(f"code 0x{code:02x} at offset {i} runs past the end ({n})", data)
            return bytes(out[1:])
        code = out[j]
        out[j] = 0
        i = j


def _cobs_decode_general(data: bytes) -> bytes:
    n = len(data)
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        j = i + code
        if j > n:
            raise CobsError(f"code 0x{code:02x} at offset {i} runs past the end ({n})", data)
        out += data[i + 1 : j]
        i = j
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)
