"""The Motion service: every way a tile's legs are told to move or hold.

One place for what the motion requests (SetPose, SetJointAngles, StagePose,
Commit, Hold, Stop, EmergencyStop), the watchdog and the lifecycle do to the
legs, over :class:`~tilenet.agent.state.AgentState` and the tile's
:class:`~tilenet.motor_driver.MotorDriver`:

* **IK and saturation** (:meth:`Motion.solve_pose`): an array-frame pose → the
  tile's joint angles, in the tile's own frame (δ_tile = δ − yaw); with
  ``saturate`` an unreachable φ is lowered to the workspace boundary (rounded
  down to a float32 so the reported pose is reachable as it arrives);
* **strain check** (:meth:`Motion.check_strain`) against the neighbours'
  announced targets with the array's ``strain_margin``;
* **trajectory start and stop** (:meth:`start_move`, :meth:`start_committed`,
  :meth:`stop`, :meth:`emergency_stop`, :meth:`hold_here`) on the setpoint
  generator; a new target is announced to the neighbours at once
  (:meth:`announce`, NeighbourPose on every link).

Every refusal raises :class:`~tilenet.agent.errors.Refused` before anything
moved. Poses are array-frame (δ rad in [−π, π), φ rad, r mm); θ rad, tile frame.
"""

from __future__ import annotations

import math

import numpy as np
import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import LOCAL
from firmware_proto.codec import encode
from firmware_proto.enums import Fault, NackCode
from firmware_proto.messages import Message
from tilenet.agent.errors import Refused
from tilenet.agent.network import Network
from tilenet.agent.staging import PendingStart
from tilenet.agent.state import AgentState
from tilenet.aliases import Pose
from tilenet.frames import delta_array_to_tile, wire_delta
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles, saturate_pose
from tilenet.motor_driver import MotorDriver
from tilenet.setpoints import SetpointError, SetpointGenerator

__all__ = ["Motion"]

_log = structlog.get_logger("tilenet.agent")
_HALF_PI = math.pi / 2


def _f32_floor(x: float) -> float:
    """The largest IEEE-754 binary32 value ≤ ``x``."""
    y = np.float32(x)
    if float(y) > x:
        y = np.nextafter(y, np.float32(-np.inf))
    return float(y)


def _wire_pose(delta: float, phi: float, r: float) -> Pose:
    """A pose clamped into the wire ranges (δ [−π, π), φ [0, π/2], r [0, 500] mm)."""
    return (wire_delta(delta), min(max(phi, 0.0), _HALF_PI), min(max(r, 0.0), 500.0))


class Motion:
    """IK, saturation, strain check and trajectory start/stop of one tile."""

    __slots__ = ("driver", "net", "st")

    def __init__(self, st: AgentState, driver: MotorDriver, net: Network) -> None:
        self.st = st
        self.driver = driver
        self.net = net

    # ------------------------------------------------------------------ poses

    def pose_from_theta(self, theta: np.ndarray) -> Pose:
        """Array-frame pose of joint angles ``theta`` (FK, δ + yaw, wire ranges)."""
        st = self.st
        d, p, r = pose_from_joint_angles(theta, st.tile)
        return _wire_pose(float(d) + st.yaw, float(p), float(r))

    def current_pose_now(self, now: float) -> Pose:
        """Array-frame pose from the measured angles (FK only when they changed)."""
        st = self.st
        measured = st.measured
        key = (float(measured[0]), float(measured[1]), float(measured[2]), st.yaw_turns)
        if key != st.current_pose_key:
            st.current_pose = self.pose_from_theta(measured)
            st.current_pose_key = key
        return st.current_pose

    def solve_pose(
        self, delta: float, phi: float, r: float, saturate: bool
    ) -> tuple[np.ndarray, Pose, bool]:
        """IK of an array-frame pose in this tile's frame → (θ, pose taken, saturated).

        The pose taken keeps the requested δ and r exactly (as received) and
        reports φ ≤ requested. Raises Refused(UNREACHABLE_POSE, IKFailure code).
        """
        st = self.st
        delta_tile = float(delta_array_to_tile(delta, st.yaw))
        sol = joint_angles_from_pose(delta_tile, phi, r, st.tile)
        if bool(sol.ok):
            return np.asarray(sol.theta, dtype=np.float64).reshape(3), (delta, phi, r), False
        if not saturate:
            raise Refused(NackCode.UNREACHABLE_POSE, int(sol.reason), "pose outside the workspace")
        sat = saturate_pose(delta_tile, phi, r, st.tile)
        if not bool(sat.ok):
            raise Refused(
                NackCode.UNREACHABLE_POSE, int(sol.reason), "not even flat is reachable at r"
            )
        # Report (and move to) a φ that survives the wire's float32 rounding: the
        # largest float32 not above the boundary, so the reported pose is reachable.
        phi_taken = min(_f32_floor(float(sat.phi)), phi)
        sol = joint_angles_from_pose(delta_tile, phi_taken, r, st.tile)
        if not bool(sol.ok):
            raise Refused(NackCode.UNREACHABLE_POSE, int(sol.reason), "saturation failed")
        theta = np.asarray(sol.theta, dtype=np.float64).reshape(3)
        return theta, (delta, phi_taken, r), True

    def check_strain(self, pose: Pose, now: float) -> None:
        """Refuse (STRAIN_LIMIT, detail = array direction) a target that would strain
        the sheet to a fresh neighbour's announced target past the margin."""
        st = self.st
        coord = st.coord
        if coord is None:
            return
        found = st.neighbours.violation(pose, coord, st.array, now)
        if found is not None:
            direction, violation = found
            raise Refused(NackCode.STRAIN_LIMIT, int(direction), str(violation))

    # ------------------------------------------------------------------ trajectories

    def hold_measured(self, now: float) -> None:
        """Safe hold: a fresh generator holding the measured angles (clipped to the limits).

        An untrusted reading — not finite, or any while an encoder fault is
        latched — is not held: the last valid one (``st.measured``) is. The motor
        fault watch restarts from here (a new calibration changes every reading
        at once).
        """
        st = self.st
        reading = np.asarray(self.driver.read_angles(now), dtype=np.float64)
        if not st.motor.fault & Fault.ENCODER and bool(np.all(np.isfinite(reading))):
            st.measured = reading
        measured = st.measured
        st.motor.rebase((float(measured[0]), float(measured[1]), float(measured[2])), now)
        theta0 = np.clip(measured, st.tile.theta_min, st.tile.theta_max)
        st.generator = SetpointGenerator(st.tile, theta0, now, rate_hz=1.0 / st.period)
        st.pending = None
        st.current_pose = self.pose_from_theta(measured)
        st.current_pose_key = None

    def hold_here(self, now: float) -> None:
        """Hold the measured angles and make them the target (boot, Hold, a trip)."""
        self.hold_measured(now)
        self.st.target_pose = self.st.current_pose

    def start_move(self, theta: np.ndarray, pose: Pose, now: float, saturated: bool) -> None:
        """Move to ``theta`` now (target ``pose``); Refused(JOINT_LIMIT) if the
        generator will not take it."""
        st = self.st
        gen = st.generator
        assert gen is not None
        try:
            gen.move_to(theta, now)
        except SetpointError as exc:
            raise Refused(NackCode.JOINT_LIMIT, 0, str(exc)) from None
        st.target_pose = pose
        st.saturated = saturated
        st.safe_hold = False
        st.pending = None
        self.announce(now)

    def start_committed(self, pending: PendingStart, now: float) -> None:
        """Start a committed move whose time has come (from the setpoint loop)."""
        st = self.st
        gen = st.generator
        assert gen is not None
        try:
            # Planned from the requested start time: the profile runs on the continuous
            # clock, so tiles whose ticks are not aligned still start together.
            gen.move_to(pending.theta, min(pending.start, now))
        except SetpointError as exc:
            _log.warning("commit_refused", tile=st.name, error=str(exc))
            return
        st.target_pose = pending.pose
        st.safe_hold = False
        st.last_commit_tick = now
        st.last_commit_start = pending.start
        self.announce(now)

    def stop(self, now: float) -> None:
        """Brake to rest and hold; a pending or staged move is discarded (§7.3)."""
        self._brake(now, latch=False)

    def emergency_stop(self, now: float) -> None:
        """Brake to rest and latch (until Resume); pending and staged moves are discarded."""
        self._brake(now, latch=True)

    def _brake(self, now: float, *, latch: bool) -> None:
        st = self.st
        gen = st.generator
        assert gen is not None
        st.pending = None
        st.staged = None
        if latch:
            gen.emergency_stop(now)
        else:
            gen.hold(now)
        st.target_pose = self.pose_from_theta(gen.target)

    # ------------------------------------------------------------------ announcements

    def announce(self, now: float) -> None:
        """NeighbourPose (current, target) on every connected cardinal link.

        At rest the content repeats every period; the encoded frame is reused
        (same seq: NeighbourPose is not de-duplicated), which keeps the
        periodic exchange — also the links' liveness signal — cheap.
        """
        st = self.st
        key = (self.current_pose_now(now), st.target_pose, st.address)
        frame = st.announce_frame
        if frame is None or key != st.announce_key:
            msg = Message(
                m.NeighbourPose(*key[0], *key[1]),
                seq=st.next_seq(),
                src=st.address,
                dst=LOCAL,
                hop_limit=1,
            )
            frame = st.announce_frame = encode(msg.forwarded())
            st.announce_key = key
        self.net.send_on_links(frame)
