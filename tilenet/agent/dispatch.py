"""The agent's request table: message type → handler and the rules around it.

One table instead of scattered ``if``s: for every request type it says which
:class:`~tilenet.agent.tile_agent.TileAgent` method executes it and

* ``reply`` — ``TYPED``: the handler returns the reply body (Pong, Info,
  PoseTaken, ...) and it is always sent for a unicast request;
  ``ACK``: an Ack is sent only if the request has ``Flags.ACK_REQUESTED``;
  ``NONE``: link-local chatter that is never answered nor counted as executed
  (NeighbourPose, LinkState).
  A refusal (:class:`Refused`) is always answered with a Nack for unicast
  requests. Broadcasts are never answered (docs/protocol.md).
* ``motion`` — refused with ``NackCode.LATCHED`` while the emergency-stop or
  the watchdog latch is set (errors and latches never move a motor).
* ``dedup`` — executed once per (src, seq); a retransmission (same type and
  body) is answered with the stored reply and not executed again; another
  request reusing the (src, seq) is executed and replaces the stored reply.
  NeighbourPose and LinkState are exempt (periodic link-local state; unassigned
  tiles all share the UNASSIGNED source).

Replies (frames with ``Flags.RESPONSE``) addressed to a tile are not requests;
the agent counts and drops them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from firmware_proto import messages as m
from firmware_proto.enums import NackCode

__all__ = ["RULES", "Refused", "Reply", "Rule"]


class Reply(enum.Enum):
    TYPED = "typed"
    ACK = "ack"
    NONE = "none"


class Refused(Exception):
    """A handler refuses a request: answered with Nack ``code`` / ``detail``.

    Raised *before* anything moved; ``reason`` is for logs only.
    """

    def __init__(self, code: NackCode, detail: int = 0, reason: str = "") -> None:
        self.code = code
        self.detail = detail
        self.reason = reason
        super().__init__(f"{code.name} (detail {detail}): {reason}")


@dataclass(frozen=True, slots=True)
class Rule:
    """How one request type is executed (see the module docstring)."""

    handler: str
    reply: Reply
    motion: bool = False
    dedup: bool = True


_T, _A, _N = Reply.TYPED, Reply.ACK, Reply.NONE

#: Request type id → rule. Types not listed here (Ack, Nack, Pong, Info, PoseTaken,
#: StateReport, NeighbourReport, Calibration, ConfigValue) are replies: never executed.
RULES: dict[int, Rule] = {
    m.Enumerate.TYPE: Rule("on_enumerate", _A),
    m.Assign.TYPE: Rule("on_assign", _A),
    m.GetNeighbours.TYPE: Rule("on_get_neighbours", _T),
    m.Ping.TYPE: Rule("on_ping", _T),
    m.GetInfo.TYPE: Rule("on_get_info", _T),
    m.SetPose.TYPE: Rule("on_set_pose", _T, motion=True),
    m.SetJointAngles.TYPE: Rule("on_set_joint_angles", _A, motion=True),
    m.Hold.TYPE: Rule("on_hold", _A),
    m.Vibrate.TYPE: Rule("on_vibrate", _A, motion=True),
    m.StagePose.TYPE: Rule("on_stage_pose", _T, motion=True),
    m.Commit.TYPE: Rule("on_commit", _A, motion=True),
    m.Stop.TYPE: Rule("on_stop", _A),
    m.EmergencyStop.TYPE: Rule("on_emergency_stop", _A),
    m.Resume.TYPE: Rule("on_resume", _A),
    m.Heartbeat.TYPE: Rule("on_heartbeat", _A),
    m.GetState.TYPE: Rule("on_get_state", _T),
    m.StreamState.TYPE: Rule("on_stream_state", _A),
    m.NeighbourPose.TYPE: Rule("on_neighbour_pose", _N, dedup=False),
    m.LinkState.TYPE: Rule("on_link_state", _N, dedup=False),
    m.SetCalibration.TYPE: Rule("on_set_calibration", _A),
    m.GetCalibration.TYPE: Rule("on_get_calibration", _T),
    m.GetConfig.TYPE: Rule("on_get_config", _T),
    m.SetConfig.TYPE: Rule("on_set_config", _T),
    m.LinkDisable.TYPE: Rule("on_link_disable", _A),
}
