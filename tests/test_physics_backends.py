"""Choosing a physics backend by name; the MuJoCo one is optional (no mujoco needed here)."""

from __future__ import annotations

import importlib
import types

import numpy as np
import pytest

from sim.physics import Surface25D
from sim.physics.backends import (
    PHYSICS_BACKENDS,
    BackendUnavailableError,
    UnknownBackendError,
    backend_available,
    make_physics,
)
from tilenet.geometry import ArrayGeometry


def test_25d_is_built_with_seed_and_poses() -> None:
    poses = np.zeros((2, 2, 3))
    poses[..., 2] = 95.0
    sim = make_physics("25d", ArrayGeometry(), seed=3, poses=poses)
    assert isinstance(sim, Surface25D)
    assert float(sim.height_at(-130.5, -130.5)) == pytest.approx(105.0)
    assert backend_available("25d")


def test_unknown_name_lists_the_choices() -> None:
    assert PHYSICS_BACKENDS == ("25d", "sheet", "mujoco")
    with pytest.raises(UnknownBackendError, match="one of 25d, sheet, mujoco") as err:
        make_physics("bullet", ArrayGeometry())
    assert err.value.name == "bullet"
    with pytest.raises(UnknownBackendError):
        backend_available("bullet")


def test_missing_mujoco_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module

    def no_mujoco(name: str, package: str | None = None) -> types.ModuleType:
        if name == "mujoco":
            raise ImportError("No module named 'mujoco'")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", no_mujoco)
    assert not backend_available("mujoco")
    with pytest.raises(BackendUnavailableError, match=r"\[mujoco\] extra") as err:
        make_physics("mujoco", ArrayGeometry())
    assert err.value.extra == "mujoco"
    assert "mujoco-core==4.0.1" in str(err.value)


def test_wrong_mujoco_version_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module
    fake = types.ModuleType("mujoco")
    fake.__version__ = "3.3.0"  # type: ignore[attr-defined]

    def old_mujoco(name: str, package: str | None = None) -> types.ModuleType:
        return fake if name == "mujoco" else real(name, package)

    monkeypatch.setattr(importlib, "import_module", old_mujoco)
    with pytest.raises(BackendUnavailableError, match=r"3\.3\.0 is installed"):
        make_physics("mujoco", ArrayGeometry())
