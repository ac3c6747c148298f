"""The envelope: a :class:`Message` is one frame's routing header around a body.

A reply has Flags.RESPONSE, dst = request src, seq = request seq, and reports
the request's ``hops`` as ``request_hops`` (:meth:`Message.reply`, ``ack``, ``nack``).
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, replace
from dataclasses import field as dc_field

from firmware_proto.enums import NackCode
from firmware_proto.errors import (
    BadBody,
    HeaderError,
    MessageValueError,
    SchemaMismatch,
    UnknownType,
    VersionMismatch,
)
from firmware_proto.header import DEFAULT_HOP_LIMIT, PROTOCOL_VERSION, Flags
from firmware_proto.messages.body import Body
from firmware_proto.messages.replies import Ack, Nack
from firmware_proto.messages.schema import CATALOGUE, SCHEMA_FINGERPRINT

__all__ = ["FLAGS_BY_BYTE", "Message", "nack_for_error"]

_setattr = object.__setattr__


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
            _setattr(self, "flags", FLAGS_BY_BYTE[flags])
        hops, hop_limit = self.hops, self.hop_limit
        if type(hops) is not int or not 0 <= hops <= 0xFF:
            raise MessageValueError("Message", "hops", "an int in 0..255", hops)
        if type(hop_limit) is not int or not 0 <= hop_limit <= 0xFF:
            raise MessageValueError("Message", "hop_limit", "an int in 0..255", hop_limit)

    @property
    def type(self) -> int:
        """The body's type id."""
        return self.body.TYPE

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
FLAGS_BY_BYTE: tuple[Flags, ...] = tuple(Flags(i) for i in range(256))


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
