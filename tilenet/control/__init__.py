"""The controller: the paper's manipulation state machine, sans-I/O.

Modules: ``config`` (:class:`ControllerConfig`, TOML loading), ``commands``
(the per-tick :class:`CommandSet`: MOVE / HOLD / VIBRATE per tile),
``centring`` (the PID on tilt), ``phases`` (what every controller reports:
:class:`Phase`, :class:`StepResult`), ``interface`` (the per-object controller
contract, :class:`ObjectController`), ``state_machine`` (:class:`Controller`,
the paper's machine and its transition table), ``registry`` (controllers by
name, entry point group ``tilenet.controllers``), ``material_policy`` (the
material check on a command set and the warn / saturate / refuse policies).
Nothing here does I/O or reads a clock: the coordinator
(:mod:`tilenet.coordinator`) feeds in loop times and samples and sends the
commands.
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
from tilenet.control.interface import (
    ControllerContext,
    ControllerFactory,
    MoveGate,
    ObjectController,
)
from tilenet.control.material_policy import (
    MaterialDecision,
    apply_material_policy,
    predicted_poses,
)
from tilenet.control.phases import (
    ACTIVE_PHASES,
    TERMINAL_PHASES,
    ControllerState,
    Event,
    Phase,
    PhaseChange,
    RegionEntry,
    StepResult,
    TargetError,
)
from tilenet.control.registry import (
    DEFAULT_CONTROLLER,
    ENTRY_POINT_GROUP,
    ControllerLoadError,
    UnknownControllerError,
    available_controllers,
    controller_factory,
    controller_name_for,
    make_controller,
    paper_controller,
)
from tilenet.control.state_machine import TRANSITIONS, Controller, ControllerStateError

__all__ = [
    "ACTIVE_PHASES",
    "DEFAULT_CONTROLLER",
    "ENTRY_POINT_GROUP",
    "TERMINAL_PHASES",
    "TRANSITIONS",
    "CentringGains",
    "CentringOutput",
    "CentringPID",
    "CommandKind",
    "CommandSet",
    "Controller",
    "ControllerConfig",
    "ControllerContext",
    "ControllerFactory",
    "ControllerLoadError",
    "ControllerState",
    "ControllerStateError",
    "Event",
    "Hold",
    "MaterialDecision",
    "MaterialPolicy",
    "Move",
    "MoveGate",
    "ObjectController",
    "Phase",
    "PhaseChange",
    "RegionEntry",
    "RuntimeConfig",
    "StepResult",
    "TargetError",
    "TileCommand",
    "UnknownControllerError",
    "Vibrate",
    "apply_material_policy",
    "available_controllers",
    "controller_factory",
    "controller_name_for",
    "load_controller_config",
    "make_controller",
    "paper_controller",
    "predicted_poses",
]
