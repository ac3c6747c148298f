"""ChunkBuffer: the delimiter splitter every Link shares (property tests)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_proto.link import ChunkBuffer

# Bytes biased towards the delimiter so short and empty frames are common.
stream_bytes = st.lists(st.sampled_from([0, 0, 1, 0x55, 0xFF]) | st.integers(0, 255)).map(bytes)


def drain(buf: ChunkBuffer) -> list[bytes]:
    out = []
    while (chunk := buf.take()) is not None:
        out.append(chunk)
    return out


@given(data=stream_bytes, cuts=st.lists(st.integers(0, 400)), max_frame=st.integers(1, 40))
def test_any_split_yields_the_same_chunks(data: bytes, cuts: list[int], max_frame: int) -> None:
    whole = ChunkBuffer(max_frame)
    whole.feed(data)
    expected = drain(whole)
    pieces = ChunkBuffer(max_frame)
    got: list[bytes] = []
    last = 0
    for cut in [*sorted(c % (len(data) + 1) for c in cuts), len(data)]:
        pieces.feed(data[last:cut])
        last = cut
        got += drain(pieces)
    assert got == expected
    # Nothing lost or invented: chunks plus the unterminated tail are the input.
    assert b"".join(got) + pieces.take_pending() == data
    for chunk in got:
        assert len(chunk) <= max_frame
        # Either one delimited frame, or an oversized run of exactly max_frame bytes.
        assert (chunk.endswith(b"\x00") and chunk.count(0) == 1) or (
            len(chunk) == max_frame and 0 not in chunk
        )


def test_oversized_run_then_frame() -> None:
    buf = ChunkBuffer(4)
    buf.feed(b"abcdefg\x00xy\x00")
    assert drain(buf) == [b"abcd", b"efg\x00", b"xy\x00"]
    assert buf.take_pending() == b""


def test_bad_max_frame() -> None:
    with pytest.raises(ValueError, match="max_frame"):
        ChunkBuffer(0)
