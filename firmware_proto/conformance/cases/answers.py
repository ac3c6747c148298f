"""Which request is answered with what: the flag rule (§7.1), read from the contract.

The expectations come from the message declarations (``cls.CONTRACT``) through
:mod:`firmware_proto.contract`, not from a table of their own: a request added
to the catalogue is covered here as soon as it has an example
(:func:`firmware_proto.examples.examples`).
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.contract import expects_reply, success_reply_kind
from firmware_proto.enums import ConfigKey
from firmware_proto.examples import examples
from firmware_proto.header import Flags

_ASKED = Flags.ACK_REQUESTED


def _queries() -> list[m.Body]:
    """One example body of every query type, in type-id order."""
    return [x.body for x in examples() if type(x.body).CONTRACT.query]


async def _require_answer(ep: Endpoint, message: m.Message, rule: str) -> None:
    want = success_reply_kind(message)
    assert want is not None
    reply = await ep.session.exchange(message)
    flags = "with" if message.flags & _ASKED else "without"
    require(
        isinstance(reply.body, want),
        rule,
        f"reply to {type(message.body).__name__} {flags} ACK_REQUESTED",
        expected=want.__name__,
        got=reply.body,
    )


async def _require_silence(ep: Endpoint, message: m.Message, rule: str, what: str) -> None:
    assert not expects_reply(message)
    with ep.session.capture() as seen:
        await ep.session.send(message)
        await ep.quiet()
    answers = [f for f in seen if f.seq == message.seq and f.flags & Flags.RESPONSE]
    require(
        not answers,
        rule,
        what,
        expected="no reply",
        got=[f"{type(f.body).__name__} from 0x{f.src:04x}" for f in answers],
    )


@case(
    "messages.answers",
    clause=clause("messages.answers"),
    title=(
        "queries are answered with their typed reply, other requests only with "
        "ACK_REQUESTED (typed reply or Ack), broadcasts never"
    ),
    budget_s=20.0,
)
async def answers(ep: Endpoint) -> None:
    rule = clause("messages.answers")
    tile = ep.root
    session = ep.session
    for body in _queries():
        for flags in (Flags.NONE, _ASKED):
            await _require_answer(ep, session.make(body, dst=tile, flags=flags), rule)
    # A command answered by an Ack, and one with a typed reply that is not a
    # query; both harmless: stop a stream that is not running, set a value to
    # what it already is.
    margin = await ep.config(tile, ConfigKey.STRAIN_MARGIN)
    for body in (m.StreamState(0.0), m.SetConfig(ConfigKey.STRAIN_MARGIN, margin)):
        await _require_answer(ep, session.make(body, dst=tile, flags=_ASKED), rule)
        name = type(body).__name__
        unasked = session.make(body, dst=tile)
        await _require_silence(ep, unasked, rule, f"reply to {name} without ACK_REQUESTED")
    for body in _queries()[:1]:
        sent = session.make(body, dst=BROADCAST, flags=_ASKED)
        await _require_silence(ep, sent, rule, f"reply to a broadcast {type(body).__name__}")
