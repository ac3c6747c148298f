"""Discovery, identity and links: enumeration, neighbours, Ping, Info, Identify, link state.

Classes that a request names as its reply come before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from firmware_proto.addresses import MAX_COORD, Port
from firmware_proto.enums import Capability, MotorFaultKind
from firmware_proto.fields import F32, Bool, Boolx, Bytes, Enum, Str, UInt, UIntx
from firmware_proto.messages.body import LINK_LOCAL, REPLY, Body, register, request
from firmware_proto.messages.common import Epoch, GridCols, GridRows, RequestHops

__all__ = [
    "Assign",
    "Enumerate",
    "GetInfo",
    "GetNeighbours",
    "Identify",
    "Info",
    "InjectMotorFault",
    "LinkDisable",
    "LinkState",
    "NeighbourReport",
    "Ping",
    "Pong",
]


@register(0x01)
@dataclass(frozen=True, slots=True)
class Enumerate(Body):
    """Host → the tile on its USB (dst LOCAL): you are the enumeration root.

    The root takes coordinate (row, col) and mounting yaw ``yaw`` (quarter turns
    CCW), records that the host is on its USB port, acks, then sends Assign on
    each cardinal link. ``rows``/``cols`` give the grid size, 0 = unknown.
    ``epoch`` names this enumeration: the host picks a fresh one each time, and
    every tile that holds another (root, epoch) pair takes the new assignment.
    """

    CONTRACT = request()

    row: Annotated[int, UInt(0, MAX_COORD, "", "root's row (0 = north edge)")]
    col: Annotated[int, UInt(0, MAX_COORD, "", "root's column (0 = west edge)")]
    yaw: Annotated[int, UInt(0, 3, "quarter turns", "root's mounting yaw, CCW")] = 0
    rows: GridRows = 0
    cols: GridCols = 0
    epoch: Epoch = 0


@register(0x02)
@dataclass(frozen=True, slots=True)
class Assign(Body):
    """Tile → neighbour over one link (dst LOCAL, src = sender's address).

    The receiver, arriving on its physical port Q, takes coordinate
    ``neighbour_coord(src, direction)`` and yaw ``yaw_from_link(direction, Q)``,
    records ``root`` (the tile the host is attached to) for replies to HOST, and
    propagates Assign on its other links. Within one enumeration — one
    (root, epoch) pair — the first assignment wins and a later inconsistent one is
    reported as miswired in NeighbourReport; an Assign with another (root, epoch)
    than the receiver holds starts a new identity (docs/protocol.md §7.4).
    """

    CONTRACT = request(counted=False)  # tile-to-tile set-up: not in executed (§7.2.1)

    direction: Annotated[
        Port,
        Enum(
            Port, "array direction the sender transmitted toward", (Port.N, Port.E, Port.S, Port.W)
        ),
    ]
    sender_port: Annotated[int, UInt(0, 3, "", "sender's physical port (N=0,E=1,S=2,W=3)")]
    root: Annotated[int, UInt(0, 0xFFFF, "address", "address of the tile the host is attached to")]
    rows: GridRows = 0
    cols: GridCols = 0
    depth: Annotated[int, UInt(0, 255, "links", "links from the root to the receiver")] = 1
    epoch: Epoch = 0


@register(0x04)
@dataclass(frozen=True, slots=True)
class NeighbourReport(Body):
    """What a tile knows of its links, indexed by its physical port N, E, S, W.

    Sent to HOST once assigned, and in reply to GetNeighbours. ``neighbour`` is
    the address heard on that port (UNASSIGNED if none), ``neighbour_port`` the
    peer's physical port at the other end (255 if unknown). ``miswired`` marks
    ports whose Assign contradicted the first one.
    """

    CONTRACT = REPLY

    yaw: Annotated[int, UInt(0, 3, "quarter turns", "own mounting yaw learned at enumeration")]
    link_up: Annotated[tuple[bool, ...], Boolx(4, "link usable, per physical port N,E,S,W")]
    neighbour: Annotated[
        tuple[int, ...], UIntx(4, 0, 0xFFFF, "address", "neighbour address per port")
    ]
    neighbour_port: Annotated[
        tuple[int, ...], UIntx(4, 0, 255, "", "neighbour's port per port, 255 = unknown")
    ]
    miswired: Annotated[tuple[bool, ...], Boolx(4, "inconsistent Assign seen on this port")] = (
        False,
        False,
        False,
        False,
    )


@register(0x03)
@dataclass(frozen=True, slots=True)
class GetNeighbours(Body):
    """Request a NeighbourReport."""

    CONTRACT = request(NeighbourReport, query=True)


@register(0x06)
@dataclass(frozen=True, slots=True)
class Pong(Body):
    """Reply to Ping."""

    CONTRACT = REPLY

    nonce: Annotated[int, UInt(0, 0xFFFFFFFF, "", "the Ping's nonce")]
    request_hops: RequestHops = 0


@register(0x05)
@dataclass(frozen=True, slots=True)
class Ping(Body):
    """Echo request; answered by Pong with the same nonce."""

    CONTRACT = request(Pong, query=True)

    nonce: Annotated[int, UInt(0, 0xFFFFFFFF, "", "opaque value echoed back")] = 0


@register(0x08)
@dataclass(frozen=True, slots=True)
class Info(Body):
    """Identity and abilities of a tile."""

    CONTRACT = REPLY

    firmware: Annotated[str, Str(24, "firmware name and version, e.g. 'tilenet-agent 0.1.0'")]
    protocol_version: Annotated[int, UInt(0, 255, "", "PROTOCOL_VERSION the tile speaks")]
    schema_fingerprint: Annotated[
        int, UInt(0, 0xFFFFFFFF, "", "SCHEMA_FINGERPRINT of its catalogue")
    ]
    unique_id: Annotated[bytes, Bytes(16, "hardware serial (e.g. Teensy MAC / chip id)")]
    capabilities: Annotated[int, UInt(0, 0xFFFFFFFF, "", "Capability bits")] = 0

    @property
    def capability_flags(self) -> Capability:
        """``capabilities`` as Capability flags (unknown bits kept)."""
        return Capability(self.capabilities)


@register(0x07)
@dataclass(frozen=True, slots=True)
class GetInfo(Body):
    """Request Info."""

    CONTRACT = request(Info, query=True)


@register(0x09)
@dataclass(frozen=True, slots=True)
class LinkState(Body):
    """Tile → neighbours (dst LOCAL, hop_limit 0): which of my links are up.

    Indexed by **array direction** N, E, S, W. Sent on every link when enumerated,
    whenever a link goes up or down, and at least every 1 s. Routing uses it for
    its one-hop look-ahead (RouteContext.neighbour_links).
    """

    CONTRACT = LINK_LOCAL

    up: Annotated[tuple[bool, ...], Boolx(4, "link usable, per array direction N,E,S,W")]


@register(0x0A)
@dataclass(frozen=True, slots=True)
class Identify(Body):
    """Make the tile findable on the bench: blink its indicator for ``seconds``.

    The tile blinks its status LED (the Teensy's on-board LED) at 2 Hz until
    ``seconds`` after reception, then returns it to its previous meaning; a new
    Identify restarts the interval and ``seconds`` 0 stops it. Nothing moves, so it
    is answered in every mode, latched included (a latched tile is the one a person
    most needs to find), and a broadcast lights the whole array.
    """

    CONTRACT = request(broadcast=True)

    seconds: Annotated[float, F32(0.0, 600.0, "s", "how long to blink; 0 stops")] = 5.0


@register(0x38)
@dataclass(frozen=True, slots=True)
class LinkDisable(Body):
    """TEST ONLY (Capability.LINK_DISABLE): stop using physical ``port`` as if cut.

    Without the capability → Nack NOT_CAPABLE. ``disabled`` false restores it.
    """

    CONTRACT = request()

    port: Annotated[int, UInt(0, 3, "", "physical port N=0,E=1,S=2,W=3")]
    disabled: Annotated[bool, Bool("true = cut, false = restore")] = True


@register(0x39)
@dataclass(frozen=True, slots=True)
class InjectMotorFault(Body):
    """TEST ONLY (Capability.FAULT_INJECTION): make leg ``joint`` misbehave as ``kind``.

    The fault is in what the tile's fault detection sees (encoder readings) or in
    the setpoints its motor receives (a stalled leg is sent its own position): an
    injection can only make a leg hold still, never move it. NONE clears the leg.
    Without the capability → Nack NOT_CAPABLE.
    """

    CONTRACT = request()

    joint: Annotated[int, UInt(0, 2, "", "leg 0..2 (θ₁..θ₃)")]
    kind: Annotated[MotorFaultKind, Enum(MotorFaultKind, "fault to inject; NONE clears the leg")]
