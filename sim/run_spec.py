"""What the one-object and the several-object run specs check and derive alike.

:class:`sim.closed_loop.SimRunSpec` and :class:`sim.multi_loop.MultiRunSpec`
both name an array by ``rows`` × ``cols`` (with an optional geometry), a
controller configuration with an optional ``phi_meaning`` override, a physics
backend and a run time limit; these functions are the one statement of each.
"""

from __future__ import annotations

import math
from typing import Literal

from sim.physics.backends import PHYSICS_BACKENDS, backend_available
from sim.surface_loop import ClosedLoopError
from tilenet.control import ControllerConfig
from tilenet.geometry import ArrayGeometry

__all__ = ["check_physics", "check_timeout", "sized_geometry", "with_phi_meaning"]


def sized_geometry(array: ArrayGeometry | None, rows: int, cols: int) -> ArrayGeometry:
    """``array`` (default: the paper's geometry) with ``rows`` × ``cols`` tiles."""
    geom = array or ArrayGeometry()
    if (geom.rows, geom.cols) != (rows, cols):
        geom = geom.model_copy(update={"rows": rows, "cols": cols})
    return geom


def with_phi_meaning(
    controller: ControllerConfig, phi_meaning: Literal["polar", "plate_tilt"] | None
) -> ControllerConfig:
    """``controller`` with its ``phi_meaning`` replaced, unless ``phi_meaning`` is None."""
    if phi_meaning is None:
        return controller
    return controller.model_copy(update={"phi_meaning": phi_meaning})


def check_physics(physics: str) -> None:
    """:class:`ClosedLoopError` unless ``physics`` names an installed backend."""
    if physics not in PHYSICS_BACKENDS:
        raise ClosedLoopError("physics", f"one of {', '.join(PHYSICS_BACKENDS)}", physics)
    if not backend_available(physics):
        raise ClosedLoopError(
            "physics",
            f"an installed backend (for {physics!r}: pip install 'tilenet[{physics}]')",
            physics,
        )


def check_timeout(timeout_s: float) -> None:
    """:class:`ClosedLoopError` unless ``timeout_s`` is a finite time > 0 s."""
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ClosedLoopError("timeout_s", "a time > 0 s", timeout_s)
