"""Deliberate misbehaviours, for proving that the conformance suite can fail.

A correct agent runs with :data:`NO_FAULTS`. Each flag breaks one firmware rule
by **wrapping** a part of the agent — a port's receiver, port I/O, the reply
cache or the handler table — never by a branch in the core (the receive path,
the handlers, the Motion service and the setpoint loop know nothing of faults):

=========================  ===========================================================
flag                       what is wrapped, and the rule it breaks
=========================  ===========================================================
``accept_bad_crc``         each port's decoder (:class:`CrcBlindDecoder`): a frame whose
                           CRC fails is repaired and handed on as intact, so it is
                           executed (a receiver that ignores CRC errors)
``execute_duplicates``     the reply cache (:class:`ForgetfulReplyCache`) never reports
                           a retransmission, so it runs again; and the receive entry
                           (:func:`redelivering`) delivers a broadcast's duplicate copies
                           again (they are still flooded once)
``replay_other_requests``  the reply cache (:class:`SeqOnlyReplyCache`) keys on (src,
                           seq) alone: a different request reusing a seq inside the
                           window is answered with the old cached reply, not executed
``forward_to_arrival_port``  port I/O (:class:`EchoingNetwork`): a forwarded frame
                           (unicast or broadcast, USB arrival included) also goes back
                           out of the port it came in on — once per (src, seq) per
                           tile, so it shows without a forwarding storm
``never_latch_heartbeat``  the Heartbeat entry of the handler table
                           (:func:`never_latching`): heartbeat loss still puts the tile
                           in safe hold, but the next heartbeat clears the latch
``never_detect_stall``     the motor fault watch (:meth:`AgentFaults.motor_watch`): its
                           stall time is infinite, so a jammed leg is never reported
                           (the encoder rule still holds)
``refuse_identify_when_latched``  the Identify entry (:func:`identify_latching`):
                           Identify is treated as motion, refused LATCHED while latched
=========================  ===========================================================

Six more (Hold, Vibrate, config ranges, calibration, bad bodies, route-drop Nacks)
are in :mod:`tilenet.agent.faults_suite`.

:class:`AgentFaults` builds each part for the agent (a conforming part when its
flag is off), so the agent's construction has no fault branch either.
"""

from __future__ import annotations

import asyncio
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from firmware_proto import messages as m
from firmware_proto.addresses import Port
from firmware_proto.cobs import cobs_decode, cobs_encode
from firmware_proto.codec import MIN_DECODED_BYTES, Decoder, decode_frame
from firmware_proto.dedup import DedupCache
from firmware_proto.enums import NackCode
from firmware_proto.errors import CobsError, CrcError, ProtocolError
from firmware_proto.header import Header
from firmware_proto.messages import Message
from tilenet.agent import faults_suite as suite_faults
from tilenet.agent.context import AgentContext, Handler, Reply
from tilenet.agent.errors import Refused
from tilenet.agent.motor_faults import MOTOR_FAULT_LIMITS, MotorWatch
from tilenet.agent.network import Network
from tilenet.agent.ports import PortState
from tilenet.agent.receive import deliver
from tilenet.agent.reply_cache import ReplyCache
from tilenet.agent.state import AgentCounters, AgentState

__all__ = [
    "NO_FAULTS",
    "AgentFaults",
    "CrcBlindDecoder",
    "EchoingNetwork",
    "ForgetfulReplyCache",
    "Receive",
    "SeqOnlyReplyCache",
    "never_latching",
    "redelivering",
]

#: ``receive(ctx, msg, port, now)``: the receive path's entry for one decoded frame.
Receive = Callable[[AgentContext, Message, PortState, float], None]


# --------------------------------------------------------------------------- port RX


class CrcBlindDecoder(Decoder):
    """accept_bad_crc: a port decoder that repairs failed CRCs (counted as accepted)."""

    __slots__ = ("_counters",)

    def __init__(self, counters: AgentCounters) -> None:
        super().__init__()
        self._counters = counters

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message | ProtocolError]:
        out: list[Message | ProtocolError] = []
        for item in super().feed(data):
            out.append(item)  # the CRC error stays counted by the decoder
            if isinstance(item, CrcError):
                repaired = _repair_crc(item.frame)
                if repaired is not None:
                    self._counters.bad_crc_accepted += 1
                    out.append(repaired)
        return out


def _repair_crc(frame: bytes) -> Message | None:
    try:
        raw = bytearray(cobs_decode(frame))
    except CobsError:
        return None
    if len(raw) < MIN_DECODED_BYTES:
        return None
    raw[-4:] = zlib.crc32(bytes(raw[:-4])).to_bytes(4, "little")
    result = decode_frame(cobs_encode(bytes(raw)))
    return result if isinstance(result, Message) else None


# --------------------------------------------------------------------------- port TX


class EchoingNetwork(Network):
    """forward_to_arrival_port: forwarding also sends a frame back where it came from."""

    __slots__ = ("_echoed",)

    def __init__(self, st: AgentState) -> None:
        super().__init__(st)
        self._echoed = DedupCache[None](st.config.dedup_entries)

    def forward(self, msg: Message, directions: tuple[Port, ...], arrival: Port | None) -> None:
        super().forward(msg, self._and_back(msg.src, msg.seq, directions, arrival), arrival)

    def forward_frame(
        self, frame: bytes, header: Header, directions: tuple[Port, ...], arrival: Port | None
    ) -> None:
        targets = self._and_back(header.src, header.seq, directions, arrival)
        super().forward_frame(frame, header, targets, arrival)

    def _and_back(
        self, src: int, seq: int, directions: tuple[Port, ...], arrival: Port | None
    ) -> tuple[Port, ...]:
        if arrival is None or arrival in directions:
            return directions
        if self._echoed.seen(src, seq, asyncio.get_running_loop().time()):
            return directions
        return (*directions, arrival)


# --------------------------------------------------------------------------- reply cache


class ForgetfulReplyCache(ReplyCache):
    """execute_duplicates: every retransmission looks new, so it is executed again."""

    __slots__ = ()

    def lookup(self, msg: Message, now: float) -> tuple[bool, m.Body | None]:
        super().lookup(msg, now)
        return False, None


class SeqOnlyReplyCache(ReplyCache):
    """replay_other_requests: (src, seq) alone makes a retransmission."""

    __slots__ = ()

    def request_key(self, msg: Message) -> object:
        return None


# --------------------------------------------------------------------------- receive, handlers


def redelivering(receive: Receive) -> Receive:
    """execute_duplicates: ``receive``, and a broadcast's duplicate copy is delivered again."""

    def on_message(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> None:
        before = ctx.st.counters.flood_duplicates
        receive(ctx, msg, ps, now)
        if ctx.st.counters.flood_duplicates != before:
            deliver(ctx, msg, ps, now)

    return on_message


def never_latching(handler: Handler) -> Handler:
    """never_latch_heartbeat: the Heartbeat handler, then the watchdog latch is cleared."""

    def handle(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
        reply = handler(ctx, msg, ps, now)
        wd = ctx.st.watchdog
        if wd.latched:
            wd.latched = False
            ctx.st.safe_hold = False
        return reply

    return handle


def identify_latching(handler: Handler) -> Handler:
    """refuse_identify_when_latched: Identify treated as motion (refused while latched)."""

    def handle(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
        if ctx.st.latched:
            raise Refused(NackCode.LATCHED, 0, "a latch is set; send Resume")
        return handler(ctx, msg, ps, now)

    return handle


# --------------------------------------------------------------------------- the selection


@dataclass(frozen=True, slots=True)
class AgentFaults:
    """Which firmware rules to break; all ``False`` is a conforming agent.

    The methods build the agent's parts accordingly (see the module docstring).
    """

    accept_bad_crc: bool = False
    execute_duplicates: bool = False
    replay_other_requests: bool = False
    forward_to_arrival_port: bool = False
    never_latch_heartbeat: bool = False
    never_detect_stall: bool = False
    refuse_identify_when_latched: bool = False
    # The flags of tilenet.agent.faults_suite (issue 9's cases):
    ignore_hold: bool = False
    ignore_vibrate: bool = False
    unchecked_config: bool = False
    forget_calibration: bool = False
    silent_bad_body: bool = False
    silent_route_drops: bool = False
    forget_neighbour_poses: bool = False
    ignore_link_state: bool = False

    def __post_init__(self) -> None:
        for part, flags in _ONE_PART_ONE_FAULT:
            chosen = [flag for flag in flags if getattr(self, flag)]
            if len(chosen) > 1:
                raise ValueError(
                    f"AgentFaults: expected at most one of {', '.join(flags)} (each replaces"
                    f" the {part}), got {', '.join(chosen)}"
                )

    @property
    def any(self) -> bool:
        """True when at least one rule is broken."""
        return any(getattr(self, name) for name in self.__dataclass_fields__)

    def decoder(self, counters: AgentCounters) -> Decoder:
        """A port's frame decoder."""
        if self.silent_bad_body:
            return suite_faults.BadBodyBlindDecoder()
        return CrcBlindDecoder(counters) if self.accept_bad_crc else Decoder()

    def network(self, st: AgentState) -> Network:
        """The tile's port I/O."""
        if self.silent_route_drops:
            return suite_faults.SilentDropNetwork(st)
        return EchoingNetwork(st) if self.forward_to_arrival_port else Network(st)

    def reply_cache(self, capacity: int) -> ReplyCache:
        """The command de-duplication cache."""
        if self.execute_duplicates:
            return ForgetfulReplyCache(capacity)
        if self.replay_other_requests:
            return SeqOnlyReplyCache(capacity)
        return ReplyCache(capacity)

    def motor_watch(self) -> MotorWatch:
        """The motor fault watch (encoder and stall rules)."""
        if self.never_detect_stall:
            return MotorWatch(MOTOR_FAULT_LIMITS.without_stall_detection())
        return MotorWatch()

    def receive(self, receive: Receive) -> Receive:
        """The receive path's entry for decoded frames."""
        return redelivering(receive) if self.execute_duplicates else receive

    def handlers(self, table: Mapping[type[m.Body], Handler]) -> Mapping[type[m.Body], Handler]:
        """The handler table, each flag's entry wrapped (:data:`_HANDLER_FAULTS`)."""
        wrappers = [(cls, wrap) for flag, cls, wrap in _HANDLER_FAULTS if getattr(self, flag)]
        if not wrappers:
            return table
        wrapped = dict(table)
        for cls, wrap in wrappers:
            wrapped[cls] = wrap(table[cls])
        return MappingProxyType(wrapped)


#: Flags that replace the same part of the agent with another class: one at a time
#: (the methods below build one; a second flag would be silently ignored).
_ONE_PART_ONE_FAULT: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("port decoder", ("silent_bad_body", "accept_bad_crc")),
    ("port I/O", ("silent_route_drops", "forward_to_arrival_port")),
    ("reply cache", ("execute_duplicates", "replay_other_requests")),
)

#: The flags that wrap a handler: (flag, the request type whose handler, the wrapper).
_HANDLER_FAULTS: tuple[tuple[str, type[m.Body], Callable[[Handler], Handler]], ...] = (
    ("never_latch_heartbeat", m.Heartbeat, never_latching),
    ("refuse_identify_when_latched", m.Identify, identify_latching),
    ("ignore_hold", m.Hold, suite_faults.acking_only),
    ("ignore_vibrate", m.Vibrate, suite_faults.acking_only),
    ("unchecked_config", m.SetConfig, suite_faults.unchecked_config),
    ("forget_calibration", m.SetCalibration, suite_faults.acking_only),
    ("ignore_link_state", m.LinkState, suite_faults.acking_only),
    ("forget_neighbour_poses", m.NeighbourPose, suite_faults.forgetting_poses),
)


#: The conforming agent.
NO_FAULTS = AgentFaults()
