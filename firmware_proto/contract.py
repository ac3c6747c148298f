"""The message contract: which request is answered with what, read from the catalogue.

Every body class declares its :class:`Contract` once, as ``cls.CONTRACT``
(:mod:`firmware_proto.messages`). This module turns those declarations and a
frame's header into answers; the tile's dispatcher, the host session, the
conformance suite and the spec's §7.1 table all read them here.

**The flag rule** (docs/protocol.md §7.1, normative):

1. An executed unicast request with ``Flags.ACK_REQUESTED`` gets its typed
   reply (``CONTRACT.reply``) or, if it has none, an Ack.
2. An executed unicast request without the flag gets no reply, unless it is a
   query (``CONTRACT.query``): then it gets its typed reply anyway.
3. A refused unicast request always gets a Nack: errors are never silent.
4. A broadcast is never answered (success or refusal).
5. Replies and link-local chatter (NeighbourPose, LinkState) are never answered.

"Unicast" means dst is not BROADCAST (LOCAL, a tile address or HOST). A frame
with ``Flags.RESPONSE`` is a reply whatever its type, and is never answered.
"""

from __future__ import annotations

from collections.abc import Iterator

from firmware_proto.addresses import BROADCAST
from firmware_proto.header import Flags
from firmware_proto.messages import CATALOGUE, Ack, Body, Contract, Message, Nack, Role
from firmware_proto.messages.body import LINK_LOCAL, REPLY, request

__all__ = [
    "LINK_LOCAL",
    "REPLY",
    "Contract",
    "Role",
    "answers",
    "broadcasts",
    "contract_of",
    "expects_reply",
    "refusal_answered",
    "reply_classes",
    "request",
    "request_flags",
    "requests",
    "success_reply_kind",
]


def contract_of(body: Body | type[Body]) -> Contract:
    """The contract of a body or body class."""
    cls = body if isinstance(body, type) else type(body)
    return cls.CONTRACT


def _answerable(message: Message) -> bool:
    # A unicast request frame: the only kind of frame a receiver ever answers.
    return (
        type(message.body).CONTRACT.role is Role.REQUEST
        and message.dst != BROADCAST
        and not message.flags & Flags.RESPONSE
    )


def success_reply_kind(message: Message) -> type[Body] | None:
    """What the receiver answers ``message`` with when it executes it; None = no reply.

    The flag rule, rules 1, 2, 4 and 5 (module docstring): the typed reply
    class or :class:`~firmware_proto.messages.Ack` for a unicast request with
    ACK_REQUESTED or for a unicast query; None otherwise.
    """
    if not _answerable(message):
        return None
    contract = type(message.body).CONTRACT
    if message.flags & Flags.ACK_REQUESTED or contract.query:
        return contract.reply or Ack
    return None


def refusal_answered(message: Message) -> bool:
    """True if a refusal of ``message`` is answered with a Nack (rule 3: every unicast request)."""
    return _answerable(message)


def expects_reply(message: Message) -> bool:
    """True if the sender of ``message`` should wait for an answer.

    That is: a correct receiver answers it whether it executes it (with
    :func:`success_reply_kind`) or refuses it (with a Nack). A unicast command
    sent without ACK_REQUESTED is answered only when refused, so a sender
    cannot wait for it: it learns nothing from silence.
    """
    return success_reply_kind(message) is not None


def request_flags(body: Body | type[Body]) -> Flags:
    """The flags a host sets on a unicast request so that it is always answered.

    ACK_REQUESTED for every request but a query (a query is answered anyway,
    and is sent without the flag). Raises ValueError for a reply or link-local type.
    """
    contract = contract_of(body)
    if contract.role is not Role.REQUEST:
        cls = body if isinstance(body, type) else type(body)
        raise ValueError(f"{cls.__name__} is a {contract.role.value} message, not a request")
    return Flags.NONE if contract.query else Flags.ACK_REQUESTED


def reply_classes(request_type: int) -> tuple[type[Body], ...]:
    """The bodies a receiver answers a request of type id ``request_type`` with.

    Its success reply (typed, or Ack) and Nack; empty for a type id that is not
    a catalogue request.
    """
    cls = CATALOGUE.get(request_type)
    if cls is None or cls.CONTRACT.role is not Role.REQUEST:
        return ()
    return (cls.CONTRACT.reply or Ack, Nack)


def answers(reply: Message, request_type: int) -> bool:
    """True if ``reply``'s body can answer a request of type id ``request_type``.

    Ack and Nack answer by their ``request_type`` field, whatever that type is
    (a Nack UNKNOWN_TYPE names a type outside the catalogue; an Ack of a request
    with a typed reply is accepted too, as it names the request it answers);
    a typed reply answers by class. Seq, source and nonce are not checked here:
    that is the exchange's job.
    """
    body = reply.body
    if isinstance(body, (Ack, Nack)):
        return body.request_type == request_type
    cls = CATALOGUE.get(request_type)
    if cls is None or cls.CONTRACT.role is not Role.REQUEST:
        return False
    return cls.CONTRACT.reply is type(body)


def requests() -> Iterator[type[Body]]:
    """Every request class of the catalogue, in type-id order."""
    return (cls for cls in CATALOGUE.values() if cls.CONTRACT.role is Role.REQUEST)


def broadcasts() -> Iterator[type[Body]]:
    """Every request class that may be broadcast, in type-id order."""
    return (cls for cls in requests() if cls.CONTRACT.broadcast)
