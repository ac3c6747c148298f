"""Addresses and ports.

A tile's address is its grid coordinate, assigned at enumeration:
``(row << 8) | col`` with row, col in 0..254 (row 0 = north edge, col 0 = west
edge, as in ``tilenet.geometry``). Addresses with a high byte of 0xFF are
reserved:

=============  ======  ==============================================================
name           value   meaning
=============  ======  ==============================================================
BROADCAST      0xFFFF  every tile; flooded with (src, seq) de-duplication
UNASSIGNED     0xFFFE  source address of a tile that has not been enumerated yet
HOST           0xFFFD  the host (coordinator); reached via the enumeration root's USB
LOCAL          0xFFFC  "the endpoint at the other end of this link"; never forwarded
=============  ======  ==============================================================

Ports: a tile has four cardinal UART ports named in its **own** frame (N = the
tile's +y side) plus USB. Routing works in **array directions** (N = toward row 0);
a tile mounted with yaw k quarter turns counter-clockwise has its port p facing
array direction ``(p - k) mod 4`` (N=0, E=1, S=2, W=3 run clockwise).
"""

from __future__ import annotations

import enum

__all__ = [
    "BROADCAST",
    "HOST",
    "LOCAL",
    "MAX_COORD",
    "UNASSIGNED",
    "Port",
    "direction_of_port",
    "is_tile_address",
    "neighbour_coord",
    "opposite",
    "port_of_direction",
    "tile_address",
    "tile_coord",
    "yaw_from_link",
]

BROADCAST: int = 0xFFFF
UNASSIGNED: int = 0xFFFE
HOST: int = 0xFFFD
LOCAL: int = 0xFFFC
#: Largest row or column index.
MAX_COORD: int = 254


class Port(enum.IntEnum):
    """A tile's link ports. N/E/S/W are also used as array directions."""

    N = 0
    E = 1
    S = 2
    W = 3
    USB = 4


_STEP: dict[Port, tuple[int, int]] = {
    Port.N: (-1, 0),
    Port.E: (0, 1),
    Port.S: (1, 0),
    Port.W: (0, -1),
}


def tile_address(row: int, col: int) -> int:
    """Address of tile (row, col). Raises ValueError outside 0..254."""
    if not (0 <= row <= MAX_COORD and 0 <= col <= MAX_COORD):
        raise ValueError(f"tile coordinate must be in 0..{MAX_COORD}, got ({row}, {col})")
    return (row << 8) | col


def tile_coord(address: int) -> tuple[int, int]:
    """(row, col) of a tile address. Raises ValueError for reserved addresses."""
    if not is_tile_address(address):
        raise ValueError(f"0x{address:04x} is not a tile address")
    return address >> 8, address & 0xFF


def is_tile_address(address: int) -> bool:
    """True for a grid coordinate address (not broadcast/host/local/unassigned)."""
    return 0 <= address <= 0xFFFF and (address >> 8) <= MAX_COORD and (address & 0xFF) <= MAX_COORD


def opposite(direction: Port) -> Port:
    """The opposite cardinal direction (N↔S, E↔W)."""
    if direction is Port.USB:
        raise ValueError("USB has no opposite")
    return Port((direction + 2) % 4)


def direction_of_port(port: Port | int, yaw_turns: int) -> Port:
    """Array direction faced by physical ``port`` (Port or 0..4), tile mounted ``yaw_turns`` CCW."""
    if port == Port.USB:
        return Port.USB
    return Port((port - yaw_turns) % 4)


def port_of_direction(direction: Port | int, yaw_turns: int) -> Port:
    """Physical port facing array ``direction`` (Port or 0..4), tile mounted ``yaw_turns`` CCW."""
    if direction == Port.USB:
        return Port.USB
    return Port((direction + yaw_turns) % 4)


def neighbour_coord(row: int, col: int, direction: Port) -> tuple[int, int]:
    """Grid coordinate one step from (row, col) in array ``direction`` (may be off-grid)."""
    dr, dc = _STEP[direction]
    return row + dr, col + dc


def yaw_from_link(sender_direction: Port, arrival_port: Port) -> int:
    """Receiver's mounting yaw (quarter turns CCW) learned from an Assign.

    The sender sent toward array direction ``sender_direction``; the frame arrived
    on the receiver's physical ``arrival_port``, which therefore faces
    ``opposite(sender_direction)`` in the array frame.
    """
    return (arrival_port - opposite(sender_direction)) % 4
