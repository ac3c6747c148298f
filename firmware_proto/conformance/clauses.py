"""The spec clauses the conformance cases cite (docs/protocol.md, one table to keep in step).

Each value is the section mark printed next to a case's result, so a firmware
engineer reading a failure goes straight to the rule it broke.
"""

from __future__ import annotations

__all__ = ["CLAUSES", "clause"]

#: Rule name → section of docs/protocol.md.
CLAUSES: dict[str, str] = {
    "framing": "§2.4",  # receiving: collect to 0x00, decode, answer
    "framing.crc": "§2.6",  # crc/cobs/truncated/too_long dropped silently
    "framing.resync": "§2.4",  # one failure never affects the next frame
    "framing.max_frame": "§2.2",  # 256 wire bytes; too_long resynchronises (§2.4)
    "state.counters": "§2.5",  # error counters in StateReport.decode_errors
    "header.reply": "§3",  # RESPONSE, seq echoed, dst = request src
    "header.version": "§4.1",
    "messages.unknown": "§4.2",
    "header.schema": "§4.3",
    "messages.info": "§4.3",  # fingerprint in Info; §7.4.3 host checks it
    "messages.ping": "§7.1",
    "messages.identify": "§7.1",  # any mode, latched included; nothing moves
    "messages.answers": "§7.1",  # the flag rule: who is answered with what
    "motion.set_pose": "§7.2",
    "motion.trajectory": "§7.2",  # VEL_MAX/ACC_MAX, legs arrive together
    "motion.unreachable": "§7.2",
    "motion.saturate": "§7.2",
    "motion.joint_limits": "§7.2",
    "stage_commit": "§7.3",
    "enumeration": "§7.4",
    "states.estop": "§8.1",  # with §8.3 (latched until Resume)
    "states.watchdog": "§8.2",  # with §8.3
    "states.motor_faults": "§8.6",  # InjectMotorFault §8.6.4
    "forwarding.unicast": "§9.1",
    "forwarding.broadcast": "§9.2",  # with §7.1 (never answered), §9.3 (never sent back)
    "forwarding.failover": "§9.1",  # 9.1.2 fail-over; LinkDisable §9.4
    "reliability.duplicate": "§11.2",
    "state.stream": "§1.3",  # stream rate capped by the link budget; StreamState §7.1
    "messages.body": "§6.1",  # bad_body; the canonical msgpack set
    "motion.vibrate": "§7.2",
    "motion.strain": "§7.2",  # the tile's edge-neighbour check; geometry §7.2.1
    "states.hold": "§8.1",
    "config.ranges": "§10",
    "calibration": "§10",
    "forwarding.drops": "§9.1",  # 9.1.2 HOP_LIMIT / NO_ROUTE, 9.1.4 nacked and counted
}


def clause(rule: str) -> str:
    """The section mark for ``rule`` (KeyError names the unknown rule)."""
    return CLAUSES[rule]
