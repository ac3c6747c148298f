"""The request table: message class → handler. One typed table, nothing named by string.

The receive path (:func:`tilenet.agent.receive.deliver`) looks the body's class
up here and calls ``handle(ctx, msg, port, now) -> Reply``
(:mod:`tilenet.agent.context`). What surrounds the call — de-duplication, the
latch check of motion requests, whether and how the request is answered — is
the message contract's (each body class's ``CONTRACT``), not the table's.
Classes not in the table (the replies: Ack, Nack, Pong, Info, PoseTaken,
StateReport, NeighbourReport, Calibration, ConfigValue) are never executed.

The C firmware keeps the same table: an array of function pointers indexed by
type id.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from firmware_proto import messages as m
from tilenet.agent.context import Handler
from tilenet.agent.handlers import config, enumeration, link_test, motion, neighbours, queries

__all__ = ["HANDLERS"]

#: Every request (and link-local) message class and its handler, in type-id order.
HANDLERS: Mapping[type[m.Body], Handler] = MappingProxyType(
    {
        m.Enumerate: enumeration.handle_enumerate,
        m.Assign: enumeration.handle_assign,
        m.GetNeighbours: enumeration.handle_get_neighbours,
        m.Ping: queries.handle_ping,
        m.GetInfo: queries.handle_get_info,
        m.Identify: queries.handle_identify,
        m.LinkState: neighbours.handle_link_state,
        m.SetPose: motion.handle_set_pose,
        m.SetJointAngles: motion.handle_set_joint_angles,
        m.Hold: motion.handle_hold,
        m.Vibrate: motion.handle_vibrate,
        m.StagePose: motion.handle_stage_pose,
        m.Commit: motion.handle_commit,
        m.Stop: motion.handle_stop,
        m.EmergencyStop: motion.handle_emergency_stop,
        m.Resume: motion.handle_resume,
        m.Heartbeat: queries.handle_heartbeat,
        m.GetState: queries.handle_get_state,
        m.StreamState: queries.handle_stream_state,
        m.NeighbourPose: neighbours.handle_neighbour_pose,
        m.SetCalibration: config.handle_set_calibration,
        m.GetCalibration: config.handle_get_calibration,
        m.GetConfig: config.handle_get_config,
        m.SetConfig: config.handle_set_config,
        m.LinkDisable: link_test.handle_link_disable,
        m.InjectMotorFault: link_test.handle_inject_motor_fault,
    }
)
