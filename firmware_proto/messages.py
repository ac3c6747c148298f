"""The message catalogue: every message type, its type id and its fields.

A wire frame carries one :class:`Message`: the routing envelope (seq, src, dst,
flags, hops, hop_limit — see :mod:`firmware_proto.header`) around a **body**, an
instance of one of the classes below. Bodies are frozen and validated at
construction (floats rounded to binary32 there, so ``decode(encode(m)) == m``).
Each body is carried as a msgpack array of its fields in ``FIELDS`` order.

Frames of the pose and state families use the **array frame** (x east, y north,
z up; mm and rad): a pose is (δ, φ, r) with the end-effector centre O_E at
t = r·n, n = (sin φ cos δ, sin φ sin δ, cos φ); δ from +x counter-clockwise,
φ the polar angle of O_E (the plate itself tilts by 2φ under the mirror model).
Leg angles θ₁..θ₃ are rad from the tile's XY plane. Wire ranges are deliberately
wider than the workspace: a tile answers an unreachable but well-formed value
with a Nack code (UNREACHABLE_POSE, JOINT_LIMIT, ...), not BAD_BODY.

Requests and their replies (a reply has Flags.RESPONSE, dst = request src,
seq = request seq, and reports the request's ``hops`` as ``request_hops``):

=====================  =========================================
request                reply
=====================  =========================================
Enumerate, Assign      Ack
GetNeighbours          NeighbourReport
Ping                   Pong
GetInfo                Info
SetPose, StagePose     PoseTaken (or Nack)
GetState               StateReport
GetCalibration         Calibration
GetConfig, SetConfig   ConfigValue (or Nack BAD_VALUE)
other commands         Ack if ACK_REQUESTED (or Nack)
=====================  =========================================

Broadcast frames are never acked.
"""

from __future__ import annotations

import enum
import linecache
import math
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import KW_ONLY, dataclass, replace
from dataclasses import field as dc_field
from dataclasses import fields as dc_fields
from operator import attrgetter
from typing import Any, ClassVar, TypeVar

from firmware_proto.addresses import BROADCAST, MAX_COORD, Port
from firmware_proto.enums import Capability, ConfigKey, Fault, NackCode, TileMode
from firmware_proto.errors import (
    ERROR_KINDS,
    BadBody,
    HeaderError,
    MessageValueError,
    SchemaMismatch,
    UnknownType,
    VersionMismatch,
)
from firmware_proto.fields import (
    F32,
    Bool,
    Boolx,
    Bytes,
    Enum,
    F32x3,
    Field,
    Inline,
    Str,
    UInt,
    UIntx,
)
from firmware_proto.header import DEFAULT_HOP_LIMIT, PROTOCOL_VERSION, Flags

__all__ = [
    "CATALOGUE",
    "ENCODER_COUNTS",
    "SCHEMA_FINGERPRINT",
    "SCHEMA_TAGS",
    "Ack",
    "Assign",
    "Body",
    "Calibration",
    "Commit",
    "ConfigValue",
    "EmergencyStop",
    "Enumerate",
    "GetCalibration",
    "GetConfig",
    "GetInfo",
    "GetNeighbours",
    "GetState",
    "Heartbeat",
    "Hold",
    "Info",
    "LinkDisable",
    "LinkState",
    "Message",
    "Nack",
    "NeighbourPose",
    "NeighbourReport",
    "Ping",
    "Pong",
    "PoseTaken",
    "Resume",
    "SetCalibration",
    "SetConfig",
    "SetJointAngles",
    "SetPose",
    "StagePose",
    "StateReport",
    "Stop",
    "StreamState",
    "Vibrate",
    "nack_for_error",
    "schema_tag",
]

PI = math.pi
_setattr = object.__setattr__
_new = object.__new__
#: Encoder counts per revolution (AS5048A, 14 bit).
ENCODER_COUNTS = 1 << 14

# Shared field declarations (array frame, mm and rad).
_DELTA = "azimuth of O_E from array +x, counter-clockwise"
_PHI = "polar angle of O_E from the tile z axis"
_R = "distance from the base centre O_B to O_E"


def _pose_fields(prefix: str = "") -> tuple[Field, ...]:
    return (
        F32(prefix + "delta", -PI, PI, "rad", _DELTA),
        F32(prefix + "phi", 0.0, PI / 2, "rad", _PHI),
        F32(prefix + "r", 0.0, 500.0, "mm", _R),
    )


_REQUEST_HOPS = UInt("request_hops", 0, 255, "links", "hops the request had travelled on arrival")


class Role(enum.Enum):
    """What a message is for; see :class:`Contract`."""

    #: Executed by its receiver; answered as the flag rule says (firmware_proto.contract).
    REQUEST = "request"
    #: Answers a request (or reports on its own: a stream, an unsolicited report).
    #: Never executed, never answered.
    REPLY = "reply"
    #: Tile-to-neighbour chatter (dst LOCAL): taken in, never answered, not de-duplicated.
    LINK_LOCAL = "link-local"


@dataclass(frozen=True, slots=True)
class Contract:
    """How a message type is exchanged: declared once per body class as ``CONTRACT``.

    ``role``: see :class:`Role`. For requests only:

    * ``reply``: the typed reply body class on success; ``None`` means the answer
      is an :class:`Ack`. A refusal is always a :class:`Nack`.
    * ``query``: answered with its typed reply even without ``Flags.ACK_REQUESTED``
      (it asks for information, so the answer is the point). Needs ``reply``.
    * ``motion``: moves a motor; refused with ``NackCode.LATCHED`` while a latch is set.
    * ``dedup``: executed at most once per (src, seq) (docs/protocol.md §11).
    * ``broadcast``: meaningful when sent to BROADCAST (never answered then), so
      :meth:`HostSession.broadcast` accepts it.

    What a request is answered with follows from these and the frame's flags:
    :func:`firmware_proto.contract.success_reply_kind`.
    """

    role: Role
    reply: type[Body] | None = None
    query: bool = False
    motion: bool = False
    dedup: bool = True
    broadcast: bool = False

    def __post_init__(self) -> None:
        if self.role is not Role.REQUEST:
            if self.reply or self.query or self.motion or self.dedup or self.broadcast:
                raise ValueError(f"a {self.role.value} message has no request contract: {self}")
        elif self.query and self.reply is None:
            raise ValueError("a query needs a typed reply")
        elif self.reply is not None and self.reply.CONTRACT.role is not Role.REPLY:
            raise ValueError(f"{self.reply.__name__} is not a reply")

    @property
    def typed_reply(self) -> type[Body]:
        """The body that answers a successful request: ``reply``, or Ack."""
        return Ack if self.reply is None else self.reply


def request(
    reply: type[Body] | None = None,
    *,
    query: bool = False,
    motion: bool = False,
    broadcast: bool = False,
) -> Contract:
    """The contract of a request type (every request is de-duplicated)."""
    return Contract(Role.REQUEST, reply, query=query, motion=motion, broadcast=broadcast)


#: The contract of every reply and report type.
REPLY = Contract(Role.REPLY, dedup=False)
#: The contract of link-local chatter (NeighbourPose, LinkState).
LINK_LOCAL = Contract(Role.LINK_LOCAL, dedup=False)


@dataclass(frozen=True, slots=True)
class Body:
    """Base of every message body. Subclasses set TYPE, FIELDS and CONTRACT."""

    TYPE: ClassVar[int] = -1
    FIELDS: ClassVar[tuple[Field, ...]] = ()
    #: How the type is exchanged (:class:`Contract`); every catalogue class declares its own.
    CONTRACT: ClassVar[Contract] = REPLY
    #: Positional field names, filled in by registration.
    _NAMES: ClassVar[tuple[str, ...]] = ()
    _CHECKS: ClassVar[tuple[tuple[str, Any], ...]] = ()
    _GET: ClassVar[Any] = staticmethod(lambda _self: ())
    #: Body builder from a decoded list; registration installs the generated one
    #: (see _compile_builders), as it does ``__post_init__``.
    _FROM_WIRE: ClassVar[Any] = staticmethod(lambda items: _checked_from_wire(Body, items))

    def __post_init__(self) -> None:
        # Registration replaces this with the generated equivalent for each class.
        _checked_post_init(self)

    @classmethod
    def from_wire(cls, items: Sequence[Any]) -> Body:
        """Build from a decoded positional list (same validation as the constructor).

        Raises MessageValueError; the caller has checked ``len(items)``.
        """
        out: Body = cls._FROM_WIRE(items)
        return out

    def to_wire(self) -> tuple[Any, ...]:
        """The body as a positional tuple ready for msgpack (IntEnums pack as ints)."""
        out: tuple[Any, ...] = self._GET(self)
        return out


def _checked_post_init(self: Body) -> None:
    # Reference validation: every field's Field.check in order; the first bad one raises.
    owner = type(self).__name__
    for name, check in self._CHECKS:
        _setattr(self, name, check(owner, getattr(self, name)))


def _checked_from_wire(cls: type[Body], items: Sequence[Any]) -> Body:
    self = _new(cls)
    owner = cls.__name__
    for (name, check), value in zip(cls._CHECKS, items, strict=True):
        _setattr(self, name, check(owner, value))
    return self


def _slot_setter(cls: type, name: str) -> Callable[[Any, Any], None]:
    setter: Callable[[Any, Any], None] = cls.__dict__[name].__set__
    return setter


def _compile_builders(cls: type[Body]) -> tuple[Callable[[Sequence[Any]], Body], Any]:
    """Generate ``from_wire(items)`` and ``__post_init__(self)`` for ``cls`` from its FIELDS.

    Why generated (as dataclasses generates ``__init__``): the reference paths
    above make two calls per field plus a loop, several µs per body and most of
    a decode. The generated functions run every field's
    :meth:`~firmware_proto.fields.Field.inline` test in one frame and round all
    float fields to binary32 with one ``struct`` call. On the first value a test
    does not accept they hand the *original* input to the reference path, so
    the errors raised (and their wording) are exactly the reference ones. The
    source is registered with linecache, so tracebacks and debuggers show it.
    """
    names = cls._NAMES
    local = [f"v{i}" for i in range(len(names))]
    ns: dict[str, Any] = {
        "cls": cls,
        "owner": cls.__name__,
        "new": _new,
        "checked_from_wire": _checked_from_wire,
        "checked_post_init": _checked_post_init,
    }
    # Storing through the slot descriptors' __set__ skips the attribute lookup
    # object.__setattr__ does by name (and, like it, the frozen __setattr__).
    ns.update({f"{v}_set": _slot_setter(cls, n) for v, n in zip(local, names, strict=True)})

    def checks(reject: str) -> tuple[list[Inline], list[str]]:
        inl = [f.inline(v, ns, reject) for f, v in zip(cls.FIELDS, local, strict=True)]
        lines = [line for i in inl for line in i.lines]
        floats = [x for i in inl for x in i.floats]
        if floats:
            ns["f32s"] = struct.Struct(f"<{len(floats)}f")
            lines.append(f"{', '.join(floats)}, = f32s.unpack(f32s.pack({', '.join(floats)}))")
        return inl, lines

    inl, lines = checks("return checked_from_wire(cls, items)")
    src = ["def from_wire(items):"]
    if names:
        src.append(f"    {', '.join(local)}, = items")
    src += [f"    {line}" for line in lines]
    src.append("    self = new(cls)")
    src += [f"    {v}_set(self, {i.value})" for v, i in zip(local, inl, strict=True)]
    src.append("    return self")

    inl, lines = checks("return checked_post_init(self)")
    src.append("def post_init(self):")
    src += [f"    {v} = self.{n}" for v, n in zip(local, names, strict=True)]
    src += [f"    {line}" for line in lines]
    src += [f"    {v}_set(self, {i.value})" for v, i in zip(local, inl, strict=True) if not i.same]
    src.append("    return None")

    text = "\n".join(src) + "\n"
    filename = f"<firmware_proto builders {cls.__name__}>"
    linecache.cache[filename] = (len(text), None, text.splitlines(True), filename)
    exec(compile(text, filename, "exec"), ns)  # source built from our own catalogue only
    return ns["from_wire"], ns["post_init"]


CATALOGUE: dict[int, type[Body]] = {}
_B = TypeVar("_B", bound=type[Body])


def _signature(cls: type[Body]) -> str:
    return f"{cls.TYPE}:{cls.__name__}(" + ",".join(f.signature() for f in cls.FIELDS) + ")"


def schema_tag(cls: type[Body]) -> int:
    """8-bit per-type schema tag: CRC-32 of the type's signature, folded to a byte."""
    c = zlib.crc32(f"v{PROTOCOL_VERSION}/{_signature(cls)}".encode())
    return (c ^ (c >> 8) ^ (c >> 16) ^ (c >> 24)) & 0xFF


def _getter(names: tuple[str, ...]) -> Any:
    # attrgetter runs in C; it returns a bare value for one name, so wrap that case.
    if not names:
        return lambda _self: ()
    get = attrgetter(*names)
    if len(names) == 1:
        return lambda self: (get(self),)
    return get


def _register(type_id: int) -> Any:
    def deco(cls: _B) -> _B:
        if type_id in CATALOGUE:
            raise RuntimeError(f"type id 0x{type_id:02x} used twice")
        if "CONTRACT" not in cls.__dict__:
            raise RuntimeError(f"{cls.__name__}: no CONTRACT declared")
        names = tuple(f.name for f in dc_fields(cls))
        if names != tuple(f.name for f in cls.FIELDS):
            raise RuntimeError(f"{cls.__name__}: dataclass fields {names} ≠ FIELDS")
        cls.TYPE = type_id
        cls._NAMES = names
        cls._CHECKS = tuple((f.name, f.check) for f in cls.FIELDS)
        cls._GET = staticmethod(_getter(names))
        from_wire, post_init = _compile_builders(cls)
        cls._FROM_WIRE = staticmethod(from_wire)
        # The dataclass __init__ looks __post_init__ up on each call, so this takes
        # effect; setattr because mypy refuses assignment to a method.
        setattr(cls, "__post_init__", post_init)  # noqa: B010
        CATALOGUE[type_id] = cls
        return cls

    return deco


# --------------------------------------------------------------------------- discovery


@_register(0x01)
@dataclass(frozen=True, slots=True)
class Enumerate(Body):
    """Host → the tile on its USB (dst LOCAL): you are the enumeration root.

    The root takes coordinate (row, col) and mounting yaw ``yaw`` (quarter turns
    CCW), records that the host is on its USB port, acks, then sends Assign on
    each cardinal link. ``rows``/``cols`` give the grid size, 0 = unknown.
    """

    CONTRACT = request()

    FIELDS = (
        UInt("row", 0, MAX_COORD, "", "root's row (0 = north edge)"),
        UInt("col", 0, MAX_COORD, "", "root's column (0 = west edge)"),
        UInt("yaw", 0, 3, "quarter turns", "root's mounting yaw, CCW"),
        UInt("rows", 0, MAX_COORD + 1, "", "grid rows, 0 = unknown"),
        UInt("cols", 0, MAX_COORD + 1, "", "grid columns, 0 = unknown"),
    )
    row: int
    col: int
    yaw: int = 0
    rows: int = 0
    cols: int = 0


@_register(0x02)
@dataclass(frozen=True, slots=True)
class Assign(Body):
    """Tile → neighbour over one link (dst LOCAL, src = sender's address).

    The receiver, arriving on its physical port Q, takes coordinate
    ``neighbour_coord(src, direction)`` and yaw ``yaw_from_link(direction, Q)``,
    records ``root`` (the tile the host is attached to) for replies to HOST, and
    propagates Assign on its other links (first assignment wins; a later
    inconsistent one is reported as miswired in NeighbourReport).
    """

    CONTRACT = request()

    FIELDS = (
        Enum(
            "direction",
            Port,
            "array direction the sender transmitted toward",
            (Port.N, Port.E, Port.S, Port.W),
        ),
        UInt("sender_port", 0, 3, "", "sender's physical port (N=0,E=1,S=2,W=3)"),
        UInt("root", 0, 0xFFFF, "address", "address of the tile the host is attached to"),
        UInt("rows", 0, MAX_COORD + 1, "", "grid rows, 0 = unknown"),
        UInt("cols", 0, MAX_COORD + 1, "", "grid columns, 0 = unknown"),
        UInt("depth", 0, 255, "links", "links from the root to the receiver"),
    )
    direction: Port
    sender_port: int
    root: int
    rows: int = 0
    cols: int = 0
    depth: int = 1


@_register(0x04)
@dataclass(frozen=True, slots=True)
class NeighbourReport(Body):
    """What a tile knows of its links, indexed by its physical port N, E, S, W.

    Sent to HOST once assigned, and in reply to GetNeighbours. ``neighbour`` is
    the address heard on that port (UNASSIGNED if none), ``neighbour_port`` the
    peer's physical port at the other end (255 if unknown). ``miswired`` marks
    ports whose Assign contradicted the first one.
    """

    CONTRACT = REPLY

    FIELDS = (
        UInt("yaw", 0, 3, "quarter turns", "own mounting yaw learned at enumeration"),
        Boolx("link_up", 4, "", "link usable, per physical port N,E,S,W"),
        UIntx("neighbour", 4, 0, 0xFFFF, "address", "neighbour address per port"),
        UIntx("neighbour_port", 4, 0, 255, "", "neighbour's port per port, 255 = unknown"),
        Boolx("miswired", 4, "", "inconsistent Assign seen on this port"),
    )
    yaw: int
    link_up: tuple[bool, ...]
    neighbour: tuple[int, ...]
    neighbour_port: tuple[int, ...]
    miswired: tuple[bool, ...] = (False, False, False, False)


@_register(0x03)
@dataclass(frozen=True, slots=True)
class GetNeighbours(Body):
    """Request a NeighbourReport."""

    CONTRACT = request(NeighbourReport, query=True)


@_register(0x06)
@dataclass(frozen=True, slots=True)
class Pong(Body):
    """Reply to Ping."""

    CONTRACT = REPLY

    FIELDS = (UInt("nonce", 0, 0xFFFFFFFF, "", "the Ping's nonce"), _REQUEST_HOPS)
    nonce: int
    request_hops: int = 0


@_register(0x05)
@dataclass(frozen=True, slots=True)
class Ping(Body):
    """Echo request; answered by Pong with the same nonce."""

    CONTRACT = request(Pong, query=True)

    FIELDS = (UInt("nonce", 0, 0xFFFFFFFF, "", "opaque value echoed back"),)
    nonce: int = 0


@_register(0x08)
@dataclass(frozen=True, slots=True)
class Info(Body):
    """Identity and abilities of a tile."""

    CONTRACT = REPLY

    FIELDS = (
        Str("firmware", 24, "firmware name and version, e.g. 'tilenet-agent 0.1.0'"),
        UInt("protocol_version", 0, 255, "", "PROTOCOL_VERSION the tile speaks"),
        UInt("schema_fingerprint", 0, 0xFFFFFFFF, "", "SCHEMA_FINGERPRINT of its catalogue"),
        Bytes("unique_id", 16, "hardware serial (e.g. Teensy MAC / chip id)"),
        UInt("capabilities", 0, 0xFFFFFFFF, "", "Capability bits"),
    )
    firmware: str
    protocol_version: int
    schema_fingerprint: int
    unique_id: bytes
    capabilities: int = 0

    @property
    def capability_flags(self) -> Capability:
        """``capabilities`` as Capability flags (unknown bits kept)."""
        return Capability(self.capabilities)


@_register(0x07)
@dataclass(frozen=True, slots=True)
class GetInfo(Body):
    """Request Info."""

    CONTRACT = request(Info, query=True)


@_register(0x09)
@dataclass(frozen=True, slots=True)
class LinkState(Body):
    """Tile → neighbours (dst LOCAL, hop_limit 0): which of my links are up.

    Indexed by **array direction** N, E, S, W. Sent on every link when enumerated,
    whenever a link goes up or down, and at least every 1 s. Routing uses it for
    its one-hop look-ahead (RouteContext.neighbour_links).
    """

    CONTRACT = LINK_LOCAL

    FIELDS = (Boolx("up", 4, "", "link usable, per array direction N,E,S,W"),)
    up: tuple[bool, ...]


# --------------------------------------------------------------------------- motion


@_register(0x11)
@dataclass(frozen=True, slots=True)
class PoseTaken(Body):
    """Reply to SetPose/StagePose: the pose the tile moves to (array frame)."""

    CONTRACT = REPLY

    FIELDS = (
        *_pose_fields(),
        Bool("saturated", "", "true if φ was reduced"),
        _REQUEST_HOPS,
    )
    delta: float
    phi: float
    r: float
    saturated: bool = False
    request_hops: int = 0


@_register(0x10)
@dataclass(frozen=True, slots=True)
class SetPose(Body):
    """Move to pose (δ, φ, r), array frame. Reply: PoseTaken, or Nack.

    ``saturate`` false: an unreachable pose is nacked UNREACHABLE_POSE and
    nothing moves. True: the tile keeps δ and r and reduces φ to the workspace
    boundary; PoseTaken reports the pose actually taken.
    """

    CONTRACT = request(PoseTaken, motion=True)

    FIELDS = (*_pose_fields(), Bool("saturate", "", "saturate instead of rejecting"))
    delta: float
    phi: float
    r: float
    saturate: bool = False


@_register(0x12)
@dataclass(frozen=True, slots=True)
class SetJointAngles(Body):
    """Move legs 1..3 to θ (rad). Outside [theta_min, theta_max] → Nack JOINT_LIMIT."""

    CONTRACT = request(motion=True)

    FIELDS = (F32x3("theta", -PI, PI, "rad", "leg angles from the tile XY plane"),)
    theta: tuple[float, float, float]


@_register(0x13)
@dataclass(frozen=True, slots=True)
class Hold(Body):
    """Enter safe hold: hold the last measured joint angles, motors energised."""

    CONTRACT = request(broadcast=True)


@_register(0x14)
@dataclass(frozen=True, slots=True)
class Vibrate(Body):
    """Superimpose r(t) = r₀ + A·sin(2πft) on the current target; A = 0 stops it."""

    CONTRACT = request(motion=True)

    FIELDS = (
        F32("amplitude", 0.0, 100.0, "mm", "A; the tile scales it down to stay within θ limits"),
        F32("frequency", 0.0, 100.0, "Hz", "f"),
    )
    amplitude: float = 10.0
    frequency: float = 10.0


@_register(0x15)
@dataclass(frozen=True, slots=True)
class StagePose(Body):
    """Store a pose move (not started) under ``batch``. Reply: PoseTaken or Nack.

    Replaces any previously staged move. Started by a Commit of the same batch.
    """

    CONTRACT = request(PoseTaken, motion=True)

    FIELDS = (
        *_pose_fields(),
        Bool("saturate", "", "saturate instead of rejecting"),
        UInt("batch", 0, 0xFFFF, "", "batch id a Commit must name"),
    )
    delta: float
    phi: float
    r: float
    saturate: bool = False
    batch: int = 0


@_register(0x16)
@dataclass(frozen=True, slots=True)
class Commit(Body):
    """Start the staged move of ``batch``, usually broadcast.

    Received at local time t_rx with header hops h, the tile starts at
    t_rx + start_delay − h·T_hop (see :func:`firmware_proto.timing.commit_start_offset_us`).
    """

    CONTRACT = request(motion=True, broadcast=True)

    FIELDS = (
        UInt("batch", 0, 0xFFFF, "", "batch id of the staged moves to start"),
        UInt("start_delay_us", 0, 10_000_000, "µs", "delay from the root's receipt to start"),
    )
    batch: int
    start_delay_us: int


@_register(0x17)
@dataclass(frozen=True, slots=True)
class Stop(Body):
    """Decelerate at acc_max to rest and hold there (not latched)."""

    CONTRACT = request(broadcast=True)


@_register(0x18)
@dataclass(frozen=True, slots=True)
class EmergencyStop(Body):
    """Decelerate at acc_max, then hold; latched (motion commands nacked LATCHED) until Resume."""

    CONTRACT = request(broadcast=True)


@_register(0x19)
@dataclass(frozen=True, slots=True)
class Resume(Body):
    """Clear the emergency-stop and watchdog latches; the tile stays holding."""

    CONTRACT = request(broadcast=True)


@_register(0x1A)
@dataclass(frozen=True, slots=True)
class Heartbeat(Body):
    """Host keep-alive (usually broadcast). The first one arms the watchdog."""

    CONTRACT = request(broadcast=True)


# --------------------------------------------------------------------------- state


@_register(0x22)
@dataclass(frozen=True, slots=True)
class StateReport(Body):
    """A tile's state: pose (array frame, from measured θ), joints, mode, counters."""

    CONTRACT = REPLY

    FIELDS = (
        *_pose_fields(),
        F32x3("joint_target", -PI, PI, "rad", "current joint targets θ₁..θ₃"),
        F32x3("joint_measured", -PI, PI, "rad", "encoder angles θ₁..θ₃"),
        Bool("moving", "", "a move or vibration is in progress"),
        Enum("mode", TileMode, "motion state"),
        UInt("faults", 0, 0xFFFF, "", "Fault bits"),
        UIntx(
            "decode_errors",
            len(ERROR_KINDS),
            0,
            0xFFFFFFFF,
            "frames",
            "decoder error counters in ERROR_KINDS order: " + ", ".join(ERROR_KINDS),
        ),
        UInt("route_drops", 0, 0xFFFFFFFF, "frames", "frames dropped NO_ROUTE/HOP_LIMIT"),
        UInt("executed", 0, 0xFFFFFFFF, "", "commands executed (duplicates not counted)"),
    )
    delta: float
    phi: float
    r: float
    joint_target: tuple[float, float, float]
    joint_measured: tuple[float, float, float]
    moving: bool
    mode: TileMode
    faults: int
    decode_errors: tuple[int, ...]
    route_drops: int
    executed: int

    @property
    def fault_flags(self) -> Fault:
        """``faults`` as Fault flags."""
        return Fault(self.faults)


@_register(0x20)
@dataclass(frozen=True, slots=True)
class GetState(Body):
    """Request one StateReport."""

    CONTRACT = request(StateReport, query=True)


@_register(0x21)
@dataclass(frozen=True, slots=True)
class StreamState(Body):
    """Send StateReport to the requester at ``rate`` Hz (0 = stop). Reply: Ack.

    The rate SHOULD respect the link budget (:mod:`firmware_proto.budget`).
    """

    CONTRACT = request()

    FIELDS = (F32("rate", 0.0, 1000.0, "Hz", "stream rate, 0 = off"),)
    rate: float


@_register(0x23)
@dataclass(frozen=True, slots=True)
class NeighbourPose(Body):
    """Tile → neighbour (dst LOCAL): current and target pose, array frame.

    Sent on change and at the stream rate; neighbours use it for the strain check.
    """

    CONTRACT = LINK_LOCAL

    FIELDS = (*_pose_fields(), *_pose_fields("target_"))
    delta: float
    phi: float
    r: float
    target_delta: float
    target_phi: float
    target_r: float


# --------------------------------------------------------------------------- calibration, config


_ZERO = UIntx("zero", 3, 0, ENCODER_COUNTS - 1, "counts", "encoder reading at θ = 0, legs 1..3")
_REVERSED = Boolx("reversed", 3, "", "encoder counts down as θ grows, legs 1..3")


@_register(0x24)
@dataclass(frozen=True, slots=True)
class SetCalibration(Body):
    """Store encoder zero and direction per leg; persisted. Reply: Ack."""

    CONTRACT = request()

    FIELDS = (_ZERO, _REVERSED)
    zero: tuple[int, ...]
    reversed: tuple[bool, ...] = (False, False, False)


@_register(0x26)
@dataclass(frozen=True, slots=True)
class Calibration(Body):
    """The stored calibration (reply to GetCalibration)."""

    CONTRACT = REPLY

    FIELDS = (_ZERO, _REVERSED, Bool("persisted", "", "stored in non-volatile memory"))
    zero: tuple[int, ...]
    reversed: tuple[bool, ...]
    persisted: bool = True


@_register(0x25)
@dataclass(frozen=True, slots=True)
class GetCalibration(Body):
    """Request Calibration."""

    CONTRACT = request(Calibration, query=True)


@_register(0x29)
@dataclass(frozen=True, slots=True)
class ConfigValue(Body):
    """The value of a configuration variable now in force."""

    CONTRACT = REPLY

    FIELDS = (
        Enum("key", ConfigKey, "variable"),
        F32("value", -1e9, 1e9, "per key", "value"),
    )
    key: ConfigKey
    value: float


@_register(0x27)
@dataclass(frozen=True, slots=True)
class GetConfig(Body):
    """Request the value of one configuration variable. Reply: ConfigValue."""

    CONTRACT = request(ConfigValue, query=True)

    FIELDS = (Enum("key", ConfigKey, "variable; units in CONFIG_SPECS"),)
    key: ConfigKey


@_register(0x28)
@dataclass(frozen=True, slots=True)
class SetConfig(Body):
    """Set one variable. Reply: ConfigValue (in force), or Nack BAD_VALUE (detail = key)."""

    CONTRACT = request(ConfigValue)

    FIELDS = (
        Enum("key", ConfigKey, "variable; units and range in CONFIG_SPECS"),
        F32("value", -1e9, 1e9, "per key", "new value"),
    )
    key: ConfigKey
    value: float


# --------------------------------------------------------------------------- replies, test


@_register(0x30)
@dataclass(frozen=True, slots=True)
class Ack(Body):
    """Positive acknowledgement of the request with this frame's (dst, seq)."""

    CONTRACT = REPLY

    FIELDS = (UInt("request_type", 0, 255, "", "type id of the request"), _REQUEST_HOPS)
    request_type: int
    request_hops: int = 0


@_register(0x31)
@dataclass(frozen=True, slots=True)
class Nack(Body):
    """Refusal of the request with this frame's (dst, seq); nothing moved.

    A VERSION_MISMATCH nack is sent in the receiver's own version, so the
    requester learns that version from the nack's header (and from ``detail``).
    """

    CONTRACT = REPLY

    FIELDS = (
        UInt("request_type", 0, 255, "", "type id of the request"),
        Enum("code", NackCode, "why"),
        _REQUEST_HOPS,
        UInt("detail", 0, 0xFFFFFFFF, "", "code-specific detail (see NackCode)"),
    )
    request_type: int
    code: NackCode
    request_hops: int = 0
    detail: int = 0


@_register(0x38)
@dataclass(frozen=True, slots=True)
class LinkDisable(Body):
    """TEST ONLY (Capability.LINK_DISABLE): stop using physical ``port`` as if cut.

    Without the capability → Nack NOT_CAPABLE. ``disabled`` false restores it.
    """

    CONTRACT = request()

    FIELDS = (
        UInt("port", 0, 3, "", "physical port N=0,E=1,S=2,W=3"),
        Bool("disabled", "", "true = cut, false = restore"),
    )
    port: int
    disabled: bool = True


# Type-id order (classes are defined reply-first where a request names its reply).
_sorted = sorted(CATALOGUE.items())
CATALOGUE.clear()
CATALOGUE.update(_sorted)

#: CRC-32 of every type's signature, in type-id order: the catalogue's fingerprint.
SCHEMA_FINGERPRINT: int = zlib.crc32(
    f"v{PROTOCOL_VERSION}/".encode()
    + "\n".join(_signature(CATALOGUE[t]) for t in sorted(CATALOGUE)).encode()
)
#: type id → schema tag.
SCHEMA_TAGS: dict[int, int] = {t: schema_tag(c) for t, c in CATALOGUE.items()}


# --------------------------------------------------------------------------- envelope


@dataclass(frozen=True, slots=True)
class Message:
    """One frame's content: ``body`` plus its routing header fields.

    ``seq`` u16 (the sender's counter; replies echo the request's), ``src``/``dst``
    u16 addresses (:mod:`firmware_proto.addresses`), ``flags`` (Flags),
    ``hops`` links travelled (a forwarder sends ``forwarded()``), ``hop_limit``.

    ``frame_len`` is the size on the wire of the frame a decoded message came
    from, bytes, the 0x00 delimiter included; 0 for a message built locally
    (also after ``forwarded()`` or ``dataclasses.replace``). It is not part of
    equality, hashing or repr: it describes the arrival, not the message.
    """

    body: Body
    _: KW_ONLY
    seq: int
    src: int
    dst: int
    flags: Flags = Flags.NONE
    hops: int = 0
    hop_limit: int = DEFAULT_HOP_LIMIT
    frame_len: int = dc_field(default=0, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if type(self.body) not in _TYPES:
            raise MessageValueError("Message", "body", "a catalogue body", self.body)
        seq, src, dst = self.seq, self.src, self.dst
        if type(seq) is not int or not 0 <= seq <= 0xFFFF:
            raise MessageValueError("Message", "seq", "an int in 0..65535", seq)
        if type(src) is not int or not 0 <= src <= 0xFFFF:
            raise MessageValueError("Message", "src", "an int in 0..65535", src)
        if type(dst) is not int or not 0 <= dst <= 0xFFFF:
            raise MessageValueError("Message", "dst", "an int in 0..65535", dst)
        flags = self.flags
        if type(flags) is not Flags:
            if type(flags) is not int or not 0 <= flags <= 0xFF:
                raise MessageValueError("Message", "flags", "Flags (0..255)", flags)
            _setattr(self, "flags", _FLAGS[flags])
        hops, hop_limit = self.hops, self.hop_limit
        if type(hops) is not int or not 0 <= hops <= 0xFF:
            raise MessageValueError("Message", "hops", "an int in 0..255", hops)
        if type(hop_limit) is not int or not 0 <= hop_limit <= 0xFF:
            raise MessageValueError("Message", "hop_limit", "an int in 0..255", hop_limit)

    @property
    def type(self) -> int:
        """The body's type id."""
        return self.body.TYPE

    @property
    def is_broadcast(self) -> bool:
        """True if dst is BROADCAST."""
        return self.dst == BROADCAST

    def forwarded(self) -> Message:
        """This message one link further on (hops + 1). Caller checks the hop limit first."""
        return replace(self, hops=self.hops + 1)

    def reply(self, body: Body, *, src: int, hop_limit: int = DEFAULT_HOP_LIMIT) -> Message:
        """A reply from ``src`` to this request: dst = self.src, seq echoed, RESPONSE set."""
        return Message(
            body, seq=self.seq, src=src, dst=self.src, flags=Flags.RESPONSE, hop_limit=hop_limit
        )

    def ack(self, *, src: int) -> Message:
        """An Ack of this request from ``src``, reporting the hops it travelled."""
        return self.reply(Ack(self.body.TYPE, self.hops), src=src)

    def nack(self, code: NackCode, *, src: int, detail: int = 0) -> Message:
        """A Nack of this request from ``src``."""
        return self.reply(Nack(self.body.TYPE, code, self.hops, detail), src=src)


_TYPES: frozenset[type[Body]] = frozenset(CATALOGUE.values())
#: Flags for every byte value (IntFlag construction is slow on the decode path).
_FLAGS: tuple[Flags, ...] = tuple(Flags(i) for i in range(256))


(
    _set_body,
    _set_seq,
    _set_src,
    _set_dst,
    _set_flags,
    _set_hops,
    _set_hop_limit,
    _set_frame_len,
) = (_slot_setter(Message, f.name) for f in dc_fields(Message))


def trusted_message(
    body: Body,
    seq: int,
    src: int,
    dst: int,
    flags: int,
    hops: int,
    hop_limit: int,
    frame_len: int,
) -> Message:
    """Build a decoded Message without re-checking header fields the struct unpack bounded.

    ``frame_len``: wire bytes of the frame it came from, delimiter included.
    Stores through the slot descriptors (see _compile_builders): this runs once per
    decoded frame.
    """
    m = _new(Message)
    _set_body(m, body)
    _set_seq(m, seq)
    _set_src(m, src)
    _set_dst(m, dst)
    _set_flags(m, _FLAGS[flags])
    _set_hops(m, hops)
    _set_hop_limit(m, hop_limit)
    _set_frame_len(m, frame_len)
    return m


def nack_for_error(error: HeaderError, *, src: int) -> Message:
    """The Nack a receiver sends for an intact-but-unusable frame (``error.header`` valid).

    VERSION_MISMATCH carries our PROTOCOL_VERSION in ``detail``, SCHEMA_MISMATCH
    our SCHEMA_FINGERPRINT, UNKNOWN_TYPE the offending type id.
    """
    h = error.header
    if isinstance(error, VersionMismatch):
        code, detail = NackCode.VERSION_MISMATCH, PROTOCOL_VERSION
    elif isinstance(error, SchemaMismatch):
        code, detail = NackCode.SCHEMA_MISMATCH, SCHEMA_FINGERPRINT
    elif isinstance(error, UnknownType):
        code, detail = NackCode.UNKNOWN_TYPE, h.type
    elif isinstance(error, BadBody):
        code, detail = NackCode.BAD_BODY, 0
    else:
        code, detail = NackCode.INTERNAL, 0
    return Message(
        Nack(h.type, code, h.hops, detail),
        seq=h.seq,
        src=src,
        dst=h.src,
        flags=Flags.RESPONSE,
    )
