"""Learning and following the stream version of a NatNet server (sans-I/O).

Theory of operation
-------------------
A frame can only be read in its stream version's layout, and only the server
knows it. So, as the SDK does, the client always connects:

1. **Connect.** ``NAT_CONNECT`` goes from the client's command socket to the
   server's command port (1510) every ``retry_s`` until ``NAT_SERVERINFO``
   answers. The server is ``host`` when given; otherwise the source address
   of the first datagram heard (Motive multicasts from the host it runs on).
2. **Version.** The server info's NatNet version becomes the parse version.
   Servers of NatNet ≥ 4 (Motive 3) can stream another bitstream version than
   their own, so they are first asked ``NAT_REQUEST "Bitstream"`` (the SDK
   PythonClient's ``refresh_configuration``): the ``"Bitstream,M.m…"`` reply
   is the version; ``NAT_UNRECOGNIZED_REQUEST``, or no reply after
   ``BITSTREAM_ATTEMPTS`` tries ``retry_s`` apart, leaves the server info's.
   Until then frames are parsed with ``assumed_version`` if one was given,
   else not at all (counted as skipped).
3. **Bitstream changed.** A frame whose params (read at their fixed place at
   the end, before the layout is trusted) carry bit 3 — NatNetTypes.h's
   "bitstream version changed" — starts the handshake again: frames are
   skipped until the server states the new version. Only the rising edge
   counts, so a flag that stays set for a few frames restarts it once.
4. **Keep-alive.** A unicast client sends ``NAT_KEEPALIVE`` every
   ``keepalive_s``; Motive stops streaming to clients it stops hearing.

The session does no I/O: :meth:`NatNetSession.receive` takes a datagram and
returns what it held; :meth:`NatNetSession.poll` takes the loop time and
returns the packets to send now and when to poll next. Times are s on the
caller's clock (the event loop's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_frame import (
    trailing_frame_params,
)
from tilenet.tracking.natnet_packets import (
    encode_connect,
    encode_keepalive,
    encode_request,
    parse_header,
    parse_packet,
)
from tilenet.tracking.natnet_types import (
    FRAME_PARAM_BITSTREAM_CHANGED,
    NAT_FRAMEOFDATA,
    NAT_UNRECOGNIZED_REQUEST,
    CommandResponse,
    FrameOfData,
    NatNetMessage,
    NatNetVersion,
    OtherMessage,
    ServerInfo,
    check_version,
    frame_layout,
)

__all__ = ["BITSTREAM_ATTEMPTS", "NatNetSession", "SkippedFrame"]

#: ``"Bitstream"`` requests sent to a NatNet ≥ 4 server before its own version is taken.
BITSTREAM_ATTEMPTS = 2


@dataclass(frozen=True, slots=True)
class SkippedFrame:
    """A frame that was not parsed. ``reason``: ``"version unknown"`` (no server
    answer yet), ``"bitstream changed"`` (the flag; version being learned again)
    or ``"unsupported version"`` (the server streams a version outside 2.0–4.x)."""

    reason: str


#: NatNetTypes.h gives 100; python_natnet saw 0x100 from a real Motive.
_UNRECOGNIZED = frozenset({NAT_UNRECOGNIZED_REQUEST, 0x100})


def _supported(version: NatNetVersion) -> bool:
    try:
        check_version(version)
    except ValueError:
        return False
    return True


class NatNetSession:
    """The client side of the NatNet command channel (see module doc).

    ``host``: the server's address, or None to take it from the first
    datagram. ``unicast``: send keep-alives. ``assumed_version``: parse with it
    until the server answers.
    """

    def __init__(
        self,
        *,
        host: str | None,
        command_port: int,
        unicast: bool,
        assumed_version: NatNetVersion | None = None,
        retry_s: float = 1.0,
        keepalive_s: float = 1.0,
    ) -> None:
        if assumed_version is not None:
            check_version(assumed_version)
        if not (retry_s > 0 and keepalive_s > 0):
            raise ValueError(f"retry_s and keepalive_s must be > 0 s, got {retry_s}, {keepalive_s}")
        self.host = host
        self.command_port = command_port
        self.unicast = unicast
        self.assumed_version = assumed_version
        self.retry_s = retry_s
        self.keepalive_s = keepalive_s
        #: The layout frames are parsed with; None: skip frames.
        self.version: NatNetVersion | None = assumed_version
        self.server_info: ServerInfo | None = None
        #: The server's unparseable stream version, when it states one.
        self.unsupported_version: NatNetVersion | None = None
        self.handshakes = 0  #: times the version was (re)learned from a server answer
        self._handshake_pending = True
        self._flag_was_set = False
        self._outbox: list[bytes] = []
        self._connect_due = -math.inf
        self._keepalive_due = -math.inf
        self._bitstream_attempts = 0  # > 0 while a "Bitstream" query is outstanding
        self._bitstream_due = -math.inf

    @property
    def command_target(self) -> tuple[str, int] | None:
        """Where commands go: (server address, command port), or None while unknown."""
        return None if self.host is None else (self.host, self.command_port)

    @property
    def handshake_pending(self) -> bool:
        """True until the server has stated its stream version since the latest connect."""
        return self._handshake_pending or self._bitstream_attempts > 0

    # ---- incoming -----------------------------------------------------------------------

    def receive(self, data: bytes, source_host: str) -> NatNetMessage | SkippedFrame:
        """What one datagram from ``source_host`` held, after the session acted on it.

        Raises :class:`NatNetParseError` for a malformed datagram (and nothing
        else); the session state is unchanged then.
        """
        if self.host is None:
            self.host = source_host
        message_id, end = parse_header(data)
        if message_id == NAT_FRAMEOFDATA:
            return self._receive_frame(data, end)
        message = parse_packet(data, None)
        if isinstance(message, ServerInfo):
            self._on_server_info(message)
        elif isinstance(message, CommandResponse):
            self._on_response(message)
        elif isinstance(message, OtherMessage) and message.message_id in _UNRECOGNIZED:
            self._end_bitstream_query()
        return message

    def _receive_frame(self, data: bytes, end: int) -> FrameOfData | SkippedFrame:
        if self.version is None:
            unsupported = self.unsupported_version is not None
            return SkippedFrame("unsupported version" if unsupported else "version unknown")
        if self._bitstream_flag(data, end, self.version):
            if not self._flag_was_set:
                self._flag_was_set = True
                self.restart_handshake()
                return SkippedFrame("bitstream changed")
        else:
            self._flag_was_set = False
        message = parse_packet(data, self.version)
        if not isinstance(message, FrameOfData):  # pragma: no cover - id checked above
            raise NatNetParseError("frame", 0, "a frame of data", type(message).__name__)
        return message

    @staticmethod
    def _bitstream_flag(data: bytes, end: int, version: NatNetVersion) -> bool:
        if not frame_layout(version).frame_params:
            return False
        params = trailing_frame_params(data[4:end])
        return params is not None and bool(params & FRAME_PARAM_BITSTREAM_CHANGED)

    def _set_version(self, version: NatNetVersion) -> None:
        if _supported(version):
            self.version = version
            self.unsupported_version = None
        else:
            self.version = None
            self.unsupported_version = version

    def _on_server_info(self, info: ServerInfo) -> None:
        self.server_info = info
        if not self._handshake_pending:
            return  # a repeated answer (a retried connect): the version is settled
        self._handshake_pending = False
        self.handshakes += 1
        if info.natnet_version[0] >= 4:
            self._bitstream_attempts = 1
            self._bitstream_due = -math.inf  # ask at the next poll
        else:
            self._set_version(info.stream_version)

    def _on_response(self, response: CommandResponse) -> None:
        version = response.bitstream_version
        if version is not None and self._bitstream_attempts > 0:
            self._bitstream_attempts = 0
            self._set_version(version)

    def _end_bitstream_query(self) -> None:
        """No (useful) reply to "Bitstream": the server info's version is the stream's."""
        if self._bitstream_attempts > 0 and self.server_info is not None:
            self._bitstream_attempts = 0
            self._set_version(self.server_info.stream_version)

    def restart_handshake(self) -> None:
        """Forget the version and connect again now (the bitstream changed)."""
        self.version = None
        self._handshake_pending = True
        self._bitstream_attempts = 0
        self._connect_due = -math.inf

    # ---- outgoing -----------------------------------------------------------------------

    def poll(self, now: float) -> tuple[list[bytes], float]:
        """(packets to send to :attr:`command_target` now, loop time of the next poll).

        Nothing is sent while the server's address is unknown.
        """
        out, self._outbox = self._outbox, []
        if self.command_target is None:
            return [], now + self.retry_s
        if self._handshake_pending and now >= self._connect_due:
            out.append(encode_connect())
            self._connect_due = now + self.retry_s
        self._poll_bitstream(now, out)
        if self.unicast and now >= self._keepalive_due:
            out.append(encode_keepalive())
            self._keepalive_due = now + self.keepalive_s
        due = [self._keepalive_due] if self.unicast else []
        if self._handshake_pending:
            due.append(self._connect_due)
        if self._bitstream_attempts > 0:
            due.append(self._bitstream_due)
        return out, min(due) if due else now + self.retry_s

    def _poll_bitstream(self, now: float, out: list[bytes]) -> None:
        if self._bitstream_attempts == 0 or now < self._bitstream_due:
            return
        if self._bitstream_due > -math.inf:  # the previous query went unanswered
            self._bitstream_attempts += 1
        if self._bitstream_attempts > BITSTREAM_ATTEMPTS:
            self._end_bitstream_query()
            return
        out.append(encode_request("Bitstream"))
        self._bitstream_due = now + self.retry_s
