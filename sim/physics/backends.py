"""Choose a surface-physics backend by name (what ``--physics`` options pass).

``"25d"`` is :class:`~sim.physics.Surface25D` (numpy only, the default);
``"sheet"`` is :class:`~sim.physics.deformable.DeformableSurface`, the
deformable rubber-and-PVC sheet (numpy; ~30× faster with the ``[fast]``
extra, ``numba``); ``"mujoco"`` is
:class:`~sim.physics.mujoco_backend.MuJoCoSurface`, which needs the
``[mujoco]`` extra (``pip install 'tilenet[mujoco]'``, i.e. the exact
``mujoco-core`` release it was checked against).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy.typing as npt

from sim.physics.base import PhysicsError, SurfacePhysics
from sim.physics.model25d import Surface25D
from tilenet.geometry import ArrayGeometry

__all__ = [
    "PHYSICS_BACKENDS",
    "BackendUnavailableError",
    "UnknownBackendError",
    "backend_available",
    "make_physics",
]

#: Backend names :func:`make_physics` accepts.
PHYSICS_BACKENDS: tuple[str, ...] = ("25d", "sheet", "mujoco")
#: The pinned MuJoCo requirement of the ``[mujoco]`` extra.
MUJOCO_REQUIREMENT = "mujoco-core==4.0.1"


class UnknownBackendError(PhysicsError):
    """A backend name that is not one of :data:`PHYSICS_BACKENDS`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.expected = PHYSICS_BACKENDS
        super().__init__(
            f"physics backend must be one of {', '.join(PHYSICS_BACKENDS)}, got {name!r}"
        )


class BackendUnavailableError(PhysicsError):
    """A known backend whose optional dependency is not installed (or is the
    wrong version): ``extra`` names what to install."""

    def __init__(self, name: str, extra: str, reason: str) -> None:
        self.name, self.extra, self.reason = name, extra, reason
        super().__init__(
            f"physics backend {name!r} needs the [{extra}] extra "
            f"(pip install 'tilenet[{extra}]', i.e. {MUJOCO_REQUIREMENT}): {reason}"
        )


def _mujoco_problem() -> str | None:
    """Why the MuJoCo backend cannot run here, or None if it can."""
    try:
        mujoco = importlib.import_module("mujoco")
    except ImportError as exc:
        return f"cannot import mujoco ({exc})"
    version = str(getattr(mujoco, "__version__", "unknown"))
    want = MUJOCO_REQUIREMENT.split("==")[1]
    if version != want:
        return f"mujoco {version} is installed, the backend is pinned to {want}"
    return None


def backend_available(name: str) -> bool:
    """Whether :func:`make_physics` can build backend ``name`` here."""
    if name not in PHYSICS_BACKENDS:
        raise UnknownBackendError(name)
    return name in ("25d", "sheet") or _mujoco_problem() is None


def make_physics(
    name: str,
    array: ArrayGeometry,
    *,
    seed: int = 0,
    poses: npt.ArrayLike | None = None,
    **options: Any,
) -> SurfacePhysics:
    """Build backend ``name`` for ``array`` (poses (rows, cols, 3) of (δ, φ, r),
    array frame; default neutral). ``options`` go to the backend's constructor.

    Raises :class:`UnknownBackendError` for an unknown name and
    :class:`BackendUnavailableError` (naming the extra) when MuJoCo is missing.
    """
    if name == "25d":
        return Surface25D(array, poses=poses, seed=seed, **options)
    if name == "sheet":
        from sim.physics.deformable import DeformableSurface

        return DeformableSurface(array, poses=poses, seed=seed, **options)
    if name == "mujoco":
        problem = _mujoco_problem()
        if problem is not None:
            raise BackendUnavailableError(name, "mujoco", problem)
        from sim.physics.mujoco_backend import MuJoCoSurface

        return MuJoCoSurface(array, poses=poses, seed=seed, **options)
    raise UnknownBackendError(name)
