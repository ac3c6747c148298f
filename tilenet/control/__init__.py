"""The controller: the paper's manipulation state machine, sans-I/O.

Modules: ``config`` (:class:`ControllerConfig`, TOML loading), ``commands``
(the per-tick :class:`CommandSet`: MOVE / HOLD / VIBRATE per tile),
``centring`` (the PID on tilt), ``state_machine`` (:class:`Controller`, the
transition table), ``material_policy`` (the material check on a command set and
the warn / saturate / refuse policies). Nothing here does I/O or reads a clock:
the coordinator (:mod:`tilenet.coordinator`) feeds in loop times and samples
and sends the commands.
"""

from tilenet.control.centring import CentringOutput, CentringPID
from tilenet.control.commands import CommandKind, CommandSet, Hold, Move, TileCommand, Vibrate
from tilenet.control.config import (
    CentringGains,
    ControllerConfig,
    MaterialPolicy,
    RuntimeConfig,
    load_controller_config,
)
from tilenet.control.material_policy import (
    MaterialDecision,
    apply_material_policy,
    predicted_poses,
)
from tilenet.control.state_machine import (
    TERMINAL_PHASES,
    TRANSITIONS,
    Controller,
    ControllerState,
    ControllerStateError,
    Event,
    Phase,
    PhaseChange,
    RegionEntry,
    StepResult,
    TargetError,
)

__all__ = [
    "TERMINAL_PHASES",
    "TRANSITIONS",
    "CentringGains",
    "CentringOutput",
    "CentringPID",
    "CommandKind",
    "CommandSet",
    "Controller",
    "ControllerConfig",
    "ControllerState",
    "ControllerStateError",
    "Event",
    "Hold",
    "MaterialDecision",
    "MaterialPolicy",
    "Move",
    "Phase",
    "PhaseChange",
    "RegionEntry",
    "RuntimeConfig",
    "StepResult",
    "TargetError",
    "TileCommand",
    "Vibrate",
    "apply_material_policy",
    "load_controller_config",
    "predicted_poses",
]
