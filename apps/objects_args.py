"""The several-object options of ``tilenet sim run`` and ``tilenet run``, and their parsing.

``--object`` keeps its one-object meaning (a kind: ``--object puck`` with
``--start``/``--target``) and also takes a whole object,
``KIND[#ID][@X,Y]->X,Y`` (kind, tracker rigid-body id, start, target; mm,
array frame; see :func:`tilenet.tasks.parse_object`), repeatable: one
``--object`` per object. ``--tasks FILE.toml`` reads the objects (and how they
share the array) from a task file (:mod:`tilenet.tasks`); objects given with
``--object`` are added to the file's. Either makes the run a several-object
run (:mod:`apps.several_cmd`).

A malformed value is one line and exit code 2, like every other argument.
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apps.cli import UsageError
from tilenet.geometry import ConfigError
from tilenet.tasks import FleetTask, ObjectTask, load_task_file, parse_object

__all__ = ["ObjectAction", "add_object_options", "fleet_task", "several_objects"]

#: The one-object kinds of ``tilenet sim run --object``.
KINDS = ("cube", "puck", "sphere", "tetrahedron")


class ObjectAction(argparse.Action):
    """``--object``: a bare kind sets ``dest`` (one object, as before); a whole
    object ``KIND[#ID][@X,Y]->X,Y`` is appended to ``objects``."""

    def __init__(self, *args: Any, kinds: Sequence[str] | None = None, **kwargs: Any) -> None:
        self.kinds = tuple(kinds) if kinds is not None else None
        super().__init__(*args, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        text = str(values)
        if self.kinds is not None and text in self.kinds:
            setattr(namespace, self.dest, text)
            return
        objects: list[ObjectTask] = list(getattr(namespace, "objects", None) or [])
        explicit: list[bool] = list(getattr(namespace, "object_ids_given", None) or [])
        if self.kinds is not None and "->" not in text:
            raise argparse.ArgumentError(
                self,
                f"invalid choice: {text!r} (choose from {', '.join(self.kinds)}, "
                "or give a whole object KIND[#ID]@X,Y->X,Y)",
            )
        try:
            objects.append(parse_object(text, default_id=0))
        except ValueError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None
        explicit.append("#" in text)
        namespace.objects = objects
        namespace.object_ids_given = explicit


def add_object_options(
    parser: argparse.ArgumentParser,
    *,
    kinds: Sequence[str] | None = None,
    default: str | None = None,
) -> None:
    """Add ``--object`` (a kind from ``kinds`` when given, default ``default``, or a
    whole object, repeatable) and ``--tasks``."""
    single = f"a kind ({', '.join(kinds)}; default {default}) or " if kinds else ""
    parser.add_argument(
        "--object",
        action=ObjectAction,
        kinds=kinds,
        default=default,
        metavar="KIND[#ID][@X,Y]->X,Y",
        help=f"{single}an object: kind, tracker rigid-body id, start and target "
        "(mm, array frame; e.g. cube#2@-130.5,130.5->130.5,-130.5); repeat for several",
    )
    parser.set_defaults(objects=[], object_ids_given=[])
    parser.add_argument(
        "--tasks",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="several objects from a task file ([[object]] tables: kind, id, start, target)",
    )


def several_objects(args: argparse.Namespace) -> bool:
    """Whether the arguments ask for a several-object run."""
    return bool(args.objects) or args.tasks is not None


def fleet_task(args: argparse.Namespace) -> FleetTask:
    """The task from ``--tasks`` and every whole ``--object``; a :class:`UsageError`
    (one line) for a bad file or a clash of ids."""
    base: FleetTask | None = None
    if args.tasks is not None:
        try:
            base = load_task_file(args.tasks)
        except ConfigError as exc:
            raise UsageError(f"--tasks: {exc}") from None
    given: list[ObjectTask] = list(args.objects)
    explicit: list[bool] = list(args.object_ids_given)
    objects = [] if base is None else list(base.objects)
    used = {o.id for o in objects} | {o.id for o, e in zip(given, explicit, strict=True) if e}
    free = (i for i in itertools.count(1) if i not in used)
    for o, e in zip(given, explicit, strict=True):
        # An object without #ID gets the smallest id nobody uses (1, 2, … on the command line).
        objects.append(o if e else o.model_copy(update={"id": next(free)}))
    try:
        data: dict[str, Any] = {} if base is None else base.model_dump(exclude={"objects"})
        return FleetTask.model_validate({**data, "objects": [o.model_dump() for o in objects]})
    except ValueError as exc:
        raise UsageError(f"--object/--tasks: {_first_line(exc)}") from None


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return "; ".join(lines[1:3]) if len(lines) > 1 else (lines[0] if lines else type(exc).__name__)
