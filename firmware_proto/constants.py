"""Wire constants shared by the codec, the Link layer and the simulator."""

from __future__ import annotations

#: Frame delimiter on every link (COBS guarantees it never occurs inside a frame).
DELIMITER: int = 0x00

#: Largest frame on the wire, in bytes, COBS overhead and the delimiter included.
#: Sized for a Teensy serial receive buffer; a receiver drops longer runs.
MAX_FRAME_WIRE_BYTES: int = 256

#: Default UART baud rate of the tile-to-tile links (8N1: 10 bit times per byte).
DEFAULT_BAUD: int = 1_000_000
BITS_PER_BYTE_8N1: int = 10
