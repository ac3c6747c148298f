"""Controllers by name: the paper's built in, others from the ``tilenet.controllers``
entry point group, chosen per object kind.

A package adds a controller by declaring an entry point whose value is a
:data:`~tilenet.control.interface.ControllerFactory` (a callable taking a
:class:`~tilenet.control.interface.ControllerContext`)::

    # pyproject.toml of the package
    [project.entry-points."tilenet.controllers"]
    mine = "mypkg.mine:make_controller"

The name is then valid wherever a controller is chosen: ``controller =
"mine"`` for one object of a task file, or ``[controllers] cube =
"mine"`` for every object of a kind (:func:`controller_name_for`). A name
of the form ``module:attribute`` is imported directly (for a controller not
installed as a package). tilenet registers its own under the same group,
``paper`` (the paper's state machine, :func:`paper_controller`) and
``rolling`` (:mod:`tilenet.control.rolling`, what an object of a rolling kind,
:data:`ROLLING_KINDS`, gets unless told otherwise); both are also known
without the entry point, so a source checkout works uninstalled.

Errors: :class:`UnknownControllerError` (a name nobody declared, listing those
that are), :class:`ControllerLoadError` (declared, but its factory cannot be
imported, is not callable, or builds something that is not an
:class:`~tilenet.control.interface.ObjectController`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import cast

from tilenet.control.interface import ControllerContext, ControllerFactory, ObjectController
from tilenet.control.state_machine import Controller

__all__ = [
    "DEFAULT_CONTROLLER",
    "ENTRY_POINT_GROUP",
    "ROLLING_CONTROLLER",
    "ROLLING_KINDS",
    "ControllerLoadError",
    "UnknownControllerError",
    "available_controllers",
    "controller_factory",
    "controller_name_for",
    "make_controller",
    "paper_controller",
]

#: The entry point group third-party controllers are declared in.
ENTRY_POINT_GROUP = "tilenet.controllers"
#: The controller every object gets unless told otherwise.
DEFAULT_CONTROLLER = "paper"
#: The controller for an object that rolls (:mod:`tilenet.control.rolling`).
ROLLING_CONTROLLER = "rolling"
#: Object kinds that roll rather than slide: by default they get
#: :data:`ROLLING_CONTROLLER` (:func:`controller_name_for`).
ROLLING_KINDS: frozenset[str] = frozenset({"sphere"})


def paper_controller(context: ControllerContext) -> Controller:
    """The paper's state machine (:class:`~tilenet.control.state_machine.Controller`)."""
    return Controller(context.partition, context.target, context.config)


class UnknownControllerError(ValueError):
    """A controller name that is neither built in, declared in the entry point
    group, nor ``module:attribute``; ``available`` lists the known names."""

    def __init__(self, name: str, available: tuple[str, ...]) -> None:
        self.name = name
        self.available = available
        super().__init__(
            f"unknown controller {name!r}: expected one of {', '.join(available)} "
            f"(entry point group {ENTRY_POINT_GROUP!r}) or module:attribute"
        )


class ControllerLoadError(ValueError):
    """A declared controller that cannot be used: ``name`` and ``reason``."""

    def __init__(self, name: str, reason: str) -> None:
        self.name = name
        self.reason = reason
        super().__init__(f"controller {name!r} cannot be used: {reason}")


def _rolling_controller(context: ControllerContext) -> ObjectController:
    from tilenet.control.rolling import rolling_controller

    return rolling_controller(context)


_BUILT_IN: dict[str, tuple[ControllerFactory, str]] = {
    DEFAULT_CONTROLLER: (paper_controller, f"{__name__}:paper_controller"),
    ROLLING_CONTROLLER: (_rolling_controller, "tilenet.control.rolling:rolling_controller"),
}


def available_controllers() -> dict[str, str]:
    """Every known controller name → where its factory lives (``module:attribute``)."""
    found = {name: where for name, (_, where) in _BUILT_IN.items()}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found


def controller_factory(name: str) -> ControllerFactory:
    """The factory registered as ``name`` (see the module docstring)."""
    if name in _BUILT_IN:
        return _BUILT_IN[name][0]
    matches = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    try:
        if matches:
            loaded: object = matches[0].load()
        elif ":" in name:
            module, _, attr = name.partition(":")
            loaded = importlib.import_module(module)
            for part in attr.split("."):
                loaded = getattr(loaded, part)
        else:
            raise UnknownControllerError(name, tuple(sorted(available_controllers())))
    except (ImportError, AttributeError) as exc:
        raise ControllerLoadError(name, f"its factory cannot be imported ({exc})") from None
    if not callable(loaded):
        raise ControllerLoadError(name, f"expected a callable factory, got {type(loaded).__name__}")
    return cast(ControllerFactory, loaded)


def controller_name_for(
    kind: str, name: str | None = None, by_kind: Mapping[str, str] | None = None
) -> str:
    """The controller an object of ``kind`` gets: its own ``name`` if given, else
    ``by_kind[kind]``, else ``by_kind["default"]``, else by its class:
    :data:`ROLLING_CONTROLLER` for a kind in :data:`ROLLING_KINDS`,
    :data:`DEFAULT_CONTROLLER` (the paper's) for a slider."""
    if name:
        return name
    table = by_kind or {}
    by_class = ROLLING_CONTROLLER if kind in ROLLING_KINDS else DEFAULT_CONTROLLER
    return table.get(kind) or table.get("default") or by_class


def make_controller(context: ControllerContext, name: str | None = None) -> ObjectController:
    """Build the controller ``name`` (default :data:`DEFAULT_CONTROLLER`) for ``context``."""
    chosen = name or DEFAULT_CONTROLLER
    built = controller_factory(chosen)(context)
    if not isinstance(built, ObjectController):
        raise ControllerLoadError(
            chosen,
            f"its factory returned a {type(built).__name__}, expected an ObjectController "
            "(see tilenet.control.interface)",
        )
    return built
