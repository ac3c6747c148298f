"""``tilenet sim``: the simulator's commands (a subcommand group).

``serve`` (:mod:`apps.sim_serve_cmd`) is always there; the other ``sim``
subcommands register themselves: each module named in :data:`SIM_COMMANDS`
exposes ``register(sim_subparsers)`` and is imported when the parser is built
(a listed module that does not exist yet is skipped), e.g.
``apps/sim_run_cmd.py`` adds ``tilenet sim run``.
"""

from __future__ import annotations

import importlib
from typing import Any

from apps.cli import add_command
from apps.sim_serve_cmd import register_serve

#: Modules that add subcommands to ``tilenet sim`` (each has ``register(sim_subparsers)``).
SIM_COMMANDS: tuple[str, ...] = ("apps.sim_run_cmd",)

DESCRIPTION = """\
The simulator: the same tile agents and wire protocol as the hardware, on a
simulated bus with simulated motors and surface physics.

  serve   a virtual array in real time behind a pseudo-terminal (optionally with
          an object on it and a simulated Motive streaming it)
  run     one closed-loop manipulation run: coordinator, agents, bus and physics
          in one process, in virtual time
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "sim",
        help="the simulator: serve a virtual array on a pseudo-terminal, run a closed loop",
        description=DESCRIPTION,
    )
    sim_sub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND", required=True)
    register_serve(sim_sub)
    for name in SIM_COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise  # the module exists but something it imports is missing
            continue
        module.register(sim_sub)
