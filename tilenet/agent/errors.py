"""The agent's one error type: a handler refusing a request.

A refusal is raised *before* anything moved (errors never move a motor) and is
answered with a Nack carrying its ``code`` and ``detail`` (the receive path,
:func:`tilenet.agent.receive.deliver`, does the answering). In the C firmware a
handler returns the code instead of raising.
"""

from __future__ import annotations

from firmware_proto.enums import NackCode

__all__ = ["Refused"]


class Refused(Exception):
    """A handler refuses a request: answered with Nack ``code`` / ``detail``.

    ``reason`` is for logs only (it never goes on the wire).
    """

    def __init__(self, code: NackCode, detail: int = 0, reason: str = "") -> None:
        self.code = code
        self.detail = detail
        self.reason = reason
        super().__init__(f"{code.name} (detail {detail}): {reason}")
