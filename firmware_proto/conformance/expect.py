"""Request-and-expect steps the cases share: send, require the reply a rule demands.

Each step fails the case through :func:`~firmware_proto.conformance.case.require`
with the clause, what was expected and what arrived, and returns the typed reply
so the case can check its fields.
"""

from __future__ import annotations

from collections.abc import Callable

from firmware_proto import messages as m
from firmware_proto.conformance.case import require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.enums import NackCode

__all__ = [
    "FRAME_REPLY_WAIT_S",
    "expect_frame_nack",
    "expect_frame_pong",
    "expect_nack",
    "expect_pong_from",
    "require_nack",
]

#: How long a step waits for the reply to a hand-made frame, s (loop time).
FRAME_REPLY_WAIT_S = 1.0


async def expect_frame_pong(
    ep: Endpoint,
    message: m.Message,
    frame: bytes,
    rule: str,
    what: str = "reply to a valid Ping",
) -> m.Pong:
    """Send ``frame`` (carrying the Ping ``message``) and require ``Pong`` with its nonce.

    ``rule`` is a clause key (``"framing.resync"``), looked up for the failure; ``what``
    names the reply in it.
    """
    reply = await ep.session.exchange_frame(
        frame,
        seq=message.seq,
        dst=message.dst,
        request_type=m.Ping.TYPE,
        wait_s=FRAME_REPLY_WAIT_S,
    )
    assert isinstance(message.body, m.Ping)
    nonce = message.body.nonce
    got = None if reply is None else reply.body
    if not (isinstance(got, m.Pong) and got.nonce == nonce):
        require(False, clause(rule), what, expected=f"Pong({nonce})", got=got or "no reply")
    assert isinstance(got, m.Pong)
    return got


async def expect_pong_from(ep: Endpoint, request: m.Message, rule: str, what: str) -> m.Pong:
    """Exchange the Ping ``request`` and require a ``Pong`` whose source is its destination."""
    reply = await ep.session.exchange(request)
    got = reply.body
    require(
        isinstance(got, m.Pong) and reply.src == request.dst,
        rule,
        what,
        expected="Pong",
        got=f"{got!r} from 0x{reply.src:04x}",
    )
    assert isinstance(got, m.Pong)
    return got


async def expect_frame_nack(
    ep: Endpoint, frame: bytes, *, seq: int, request_type: int, rule: str, what: str
) -> m.Nack:
    """Send ``frame`` to the root as request ``seq`` of ``request_type``; require a ``Nack``."""
    reply = await ep.session.exchange_frame(
        frame, seq=seq, dst=ep.root, request_type=request_type, wait_s=FRAME_REPLY_WAIT_S
    )
    got = None if reply is None else reply.body
    if not isinstance(got, m.Nack):
        require(False, rule, what, expected="a Nack", got=got or "no reply")
    assert isinstance(got, m.Nack)
    return got


async def expect_nack(
    ep: Endpoint, tile: int, body: m.Body, code: NackCode, rule: str, what: str | None = None
) -> m.Nack:
    """Request ``body`` of ``tile`` and require ``Nack`` with ``code``.

    ``what`` names the reply in a failure (default ``reply to <body>``).
    """
    reply = await ep.session.request(body, dst=tile)
    got = reply.body
    ok = isinstance(got, m.Nack) and got.code == code
    what = f"reply to {body!r}" if what is None else what
    require(ok, rule, what, expected=f"Nack {code.name}", got=got)
    assert isinstance(got, m.Nack)
    return got


def require_nack(
    nack: m.Nack,
    rule: str,
    code: NackCode,
    *,
    detail: int,
    detail_what: str,
    show: Callable[[int], object] = lambda value: value,
) -> None:
    """Require ``nack`` to carry ``code`` and ``detail``; ``show`` formats detail values."""
    require(nack.code == code, rule, "Nack.code", expected=code.name, got=nack.code.name)
    require(
        nack.detail == detail,
        rule,
        f"Nack.detail ({detail_what})",
        expected=show(detail),
        got=show(nack.detail),
    )
