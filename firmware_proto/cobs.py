"""Consistent Overhead Byte Stuffing (Cheshire & Baker 1999), canonical form.

Our own ~30 lines rather than the ``cobs`` package: the core must stay small,
dependency-free and easy to port to firmware, and for frames < 254 bytes the
encoder is one ``split`` plus one join. Overhead: 1 byte per started 254 bytes.
"""

from __future__ import annotations

from firmware_proto.errors import CobsError

__all__ = ["cobs_decode", "cobs_decode_buffer", "cobs_encode", "cobs_max_encoded_len"]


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
    return bytes(cobs_decode_buffer(data))


def cobs_decode_buffer(data: bytes) -> bytearray:
    """:func:`cobs_decode` into a fresh bytearray (the codec's hot path skips a copy)."""
    n = len(data)
    if n == 0:
        raise CobsError("empty COBS block", data)
    if 0 in data:
        raise CobsError(f"0x00 inside the block at offset {data.index(0)}", data)
    if n < 255:
        # Every code byte after the first becomes the 0x00 it stands for, then the
        # first code byte is dropped. No code in a block this short can be a
        # valid 0xFF (no implied zero): one would point past the end, so a
        # well-formed block walks exactly onto n. Anything else (a code running
        # past the end) is left to the general path, which words the error.
        out = bytearray(data)
        j = out[0]
        while j < n:
            code = out[j]
            out[j] = 0
            j += code
        if j == n:
            del out[0]  # O(1): bytearray drops leading bytes by moving its start
            return out
    return _cobs_decode_general(data)


def _cobs_decode_general(data: bytes) -> bytearray:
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
    return out
