"""The body base class, the message contract, and registration into the catalogue.

A body class is a frozen slotted dataclass that declares, once each:

* every field, as an annotation carrying its codec
  (``delta: Annotated[float, F32(-PI, PI, "rad", "…")]``, see
  :mod:`firmware_proto.fields`); the declaration order is the wire order;
* its :class:`Contract` as ``CONTRACT``: how it is exchanged;
* its type id, given to :func:`register`.

Registration derives everything else: ``FIELDS`` (the bound codecs), the
generated builders (:mod:`firmware_proto.messages.builders`), the type's entry
in :data:`CATALOGUE` and its schema signature.
"""

from __future__ import annotations

import enum
import inspect
import typing
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from dataclasses import fields as dc_fields
from typing import Any, ClassVar, TypeVar

from firmware_proto.fields import Field
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages.builders import (
    checked_from_wire,
    checked_post_init,
    compile_builders,
    getter,
)

__all__ = [
    "CATALOGUE",
    "LINK_LOCAL",
    "REPLY",
    "Body",
    "Contract",
    "Role",
    "register",
    "request",
    "schema_tag",
    "signature",
]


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
      is an Ack. A refusal is always a Nack.
    * ``query``: answered with its typed reply even without ``Flags.ACK_REQUESTED``
      (it asks for information, so the answer is the point). Needs ``reply``.
    * ``motion``: moves a motor; refused with ``NackCode.LATCHED`` while a latch is set.
    * ``dedup``: executed at most once per (src, seq) (docs/protocol.md §11).
    * ``broadcast``: meaningful when sent to BROADCAST (never answered then), so
      ``HostSession.broadcast`` accepts it.
    * ``counted``: carried out, it counts in ``StateReport.executed`` (§7.2.1); not
      for tile-to-tile set-up (Assign).

    What a request is answered with follows from these and the frame's flags:
    :func:`firmware_proto.contract.success_reply_kind`.
    """

    role: Role
    reply: type[Body] | None = None
    query: bool = False
    motion: bool = False
    dedup: bool = True
    broadcast: bool = False
    counted: bool = False

    def __post_init__(self) -> None:
        if self.role is not Role.REQUEST:
            if (
                self.reply
                or self.query
                or self.motion
                or self.dedup
                or self.broadcast
                or self.counted
            ):
                raise ValueError(f"a {self.role.value} message has no request contract: {self}")
        elif self.query and self.reply is None:
            raise ValueError("a query needs a typed reply")
        elif self.reply is not None and self.reply.CONTRACT.role is not Role.REPLY:
            raise ValueError(f"{self.reply.__name__} is not a reply")


def request(
    reply: type[Body] | None = None,
    *,
    query: bool = False,
    motion: bool = False,
    broadcast: bool = False,
    counted: bool = True,
) -> Contract:
    """The contract of a request type (every request is de-duplicated)."""
    return Contract(
        Role.REQUEST, reply, query=query, motion=motion, broadcast=broadcast, counted=counted
    )


#: The contract of every reply and report type.
REPLY = Contract(Role.REPLY, dedup=False)
#: The contract of link-local chatter (NeighbourPose, LinkState).
LINK_LOCAL = Contract(Role.LINK_LOCAL, dedup=False)


@dataclass(frozen=True, slots=True)
class Body:
    """Base of every message body; subclasses are made by :func:`register` (module docstring)."""

    TYPE: ClassVar[int] = -1
    #: The fields' codecs in wire order, derived from the annotations at registration.
    FIELDS: ClassVar[tuple[Field, ...]] = ()
    #: How the type is exchanged (:class:`Contract`); every catalogue class declares its own.
    CONTRACT: ClassVar[Contract] = REPLY
    #: Positional field names, filled in by registration.
    _NAMES: ClassVar[tuple[str, ...]] = ()
    _CHECKS: ClassVar[tuple[tuple[str, Any], ...]] = ()
    _GET: ClassVar[Any] = staticmethod(lambda _self: ())
    #: Body builder from a decoded list; registration installs the generated one
    #: (see builders.compile_builders), as it does ``__post_init__``.
    _FROM_WIRE: ClassVar[Any] = staticmethod(lambda items: checked_from_wire(Body, items))

    def __post_init__(self) -> None:
        # Registration replaces this with the generated equivalent for each class.
        checked_post_init(self)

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


#: type id → body class, every registered type (type-id order once the catalogue is loaded).
CATALOGUE: dict[int, type[Body]] = {}
_B = TypeVar("_B", bound=type[Body])


def signature(cls: type[Body]) -> str:
    """Canonical text of a type's wire contract: type id, name, every field's signature."""
    return f"{cls.TYPE}:{cls.__name__}(" + ",".join(f.signature() for f in cls.FIELDS) + ")"


def schema_tag(cls: type[Body]) -> int:
    """8-bit per-type schema tag: CRC-32 of the type's signature, folded to a byte."""
    c = zlib.crc32(f"v{PROTOCOL_VERSION}/{signature(cls)}".encode())
    return (c ^ (c >> 8) ^ (c >> 16) ^ (c >> 24)) & 0xFF


def _field_hints(cls: type) -> dict[str, Any]:
    """The evaluated annotations of ``cls`` and its bases below Body: the fields'.

    ``typing.get_type_hints`` would evaluate Body's ClassVars too, for every
    class of the catalogue; only the fields' declarations are needed.
    """
    hints: dict[str, Any] = {}
    for klass in reversed(cls.__mro__):
        if issubclass(klass, Body) and klass is not Body:
            hints.update(inspect.get_annotations(klass, eval_str=True))
    return hints


def _wire_field(cls: type, name: str, hint: Any) -> Field:
    # The one Field in the attribute's Annotated[...] metadata, bound to its name.
    codecs = [x for x in typing.get_args(hint)[1:] if isinstance(x, Field)]
    if typing.get_origin(hint) is not typing.Annotated or len(codecs) != 1:
        raise RuntimeError(
            f"{cls.__name__}.{name}: expected Annotated[<type>, <one Field>], got {hint!r}"
        )
    return codecs[0].named(name)


def register(type_id: int) -> Callable[[_B], _B]:
    """Class decorator (outside ``@dataclass(frozen=True, slots=True)``): add to the catalogue."""

    def deco(cls: _B) -> _B:
        if type_id in CATALOGUE:
            raise RuntimeError(f"type id 0x{type_id:02x} used twice")
        for declared in ("CONTRACT", "__doc__"):
            if not cls.__dict__.get(declared):
                raise RuntimeError(f"{cls.__name__}: no {declared} declared")
        if "FIELDS" in cls.__dict__:
            raise RuntimeError(f"{cls.__name__}: FIELDS is derived from the annotations")
        names = tuple(f.name for f in dc_fields(cls))
        hints = _field_hints(cls)
        cls.TYPE = type_id
        cls.FIELDS = tuple(_wire_field(cls, n, hints[n]) for n in names)
        cls._NAMES = names
        cls._CHECKS = tuple((f.name, f.check) for f in cls.FIELDS)
        cls._GET = staticmethod(getter(names))
        from_wire, post_init = compile_builders(cls, cls.FIELDS)
        cls._FROM_WIRE = staticmethod(from_wire)
        # The dataclass __init__ looks __post_init__ up on each call, so this takes
        # effect; setattr because mypy refuses assignment to a method.
        setattr(cls, "__post_init__", post_init)  # noqa: B010
        CATALOGUE[type_id] = cls
        return cls

    return deco
