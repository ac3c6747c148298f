"""The viewer's command-line options, shared by ``sim run``, ``run`` and ``view``.

:func:`add_view_options` adds ``--view``, ``--view-save``, ``--view-port``,
``--view-grpc-port``, ``--view-hold``, ``--animate`` (and ``--speed`` for a
virtual-time run); :func:`open_view` checks them before any work starts (a
missing extra, a bad path or number is one line, exit 2) and builds the
:class:`LiveView`; :meth:`LiveView.finish` writes the animation, says where
everything went and keeps a served viewer up as asked. See ``docs/viewer.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apps.cli import UsageError
from tilenet.viewer.entities import FanoutBackend, NullBackend, ViewBackend
from tilenet.viewer.pacing import WallClockPacer
from tilenet.viewer.scene import Scene

__all__ = ["LiveView", "add_view_options", "open_view", "tcp_port", "view_requested"]


def tcp_port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port 1..65535, got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port 1..65535, got {value}")
    return value


def add_view_options(p: argparse.ArgumentParser, *, virtual_time: bool) -> None:
    """Add the viewer's options to ``p`` (``--speed`` only for virtual-time runs)."""
    g = p.add_argument_group("watching the run (docs/viewer.md)")
    g.add_argument(
        "--view",
        action="store_true",
        help="live 3D view in Rerun's local web viewer (the [viewer] extra); prints its address",
    )
    g.add_argument(
        "--view-save", type=Path, metavar="FILE.rrd", help="save the view as a Rerun recording"
    )
    g.add_argument("--view-port", type=tcp_port, default=9090, help="web viewer's port (9090)")
    g.add_argument("--view-grpc-port", type=tcp_port, default=9876, help="its data port (9876)")
    g.add_argument(
        "--view-hold",
        type=float,
        metavar="S",
        default=None,
        help="keep the viewer up S s after the run (default: until Ctrl-C on a terminal, else 0)",
    )
    g.add_argument(
        "--animate",
        type=Path,
        metavar="OUT.gif",
        help="write an animation of the run (.gif; .mp4 where ffmpeg is installed)",
    )
    if virtual_time:
        g.add_argument(
            "--view-record",
            action="store_true",
            help="put the view's records (plates, objects, sheet) in the run's recording "
            "without a viewer, for a later `tilenet view`",
        )
        g.add_argument(
            "--speed",
            type=float,
            metavar="X",
            default=None,
            help="pace virtual time at X × the wall clock (default 1 with --view, else unpaced)",
        )


def view_requested(args: argparse.Namespace) -> bool:
    """Whether any viewer option was given (the run then feeds a scene)."""
    return bool(args.view or args.view_save or args.animate or getattr(args, "view_record", False))


@dataclass
class LiveView:
    """What :func:`open_view` built: the ``scene`` to feed, the Rerun backend (if
    any), the animation backend (if any) and the ``pacer`` for virtual time."""

    scene: Scene
    rerun: Any = None
    animation: Any = None
    pacer: WallClockPacer | None = None
    hold_s: float = 0.0

    def attach_array_run(
        self, events: Any, recorder: Any, session: Any, geometry: Any, target: Any, t: float
    ) -> Any:
        """For ``tilenet run``: a :class:`~tilenet.viewer.tap.ViewTap` on the coordinator's
        ``events``, writing a ``scene`` record (``geometry``, the object's ``target``)
        and the session's link counters to the scene and the ``recorder``."""
        from tilenet.viewer.tap import ViewTap

        tap = ViewTap(self.scene, recorder=recorder, stats=lambda: session.stats)
        tap.write(
            "scene",
            t,
            source="array",
            geometry=geometry.model_dump(mode="json"),
            objects=[{"key": "0", "kind": "marker", "targets": [list(target)]}],
        )
        tap.attach(events)
        return tap

    def finish(self, prog: str) -> None:
        """Close the scene (writes the animation); report; hold a served viewer."""
        self.scene.close()
        if self.animation is not None and self.animation.written is not None:
            print(f"{prog}: wrote animation {self.animation.written}", file=sys.stderr)
        if self.rerun is not None and self.rerun.url is not None and self.hold_s > 0:
            hold = "until Ctrl-C" if math.isinf(self.hold_s) else f"for {self.hold_s:g} s"
            print(f"{prog}: viewer stays up at {self.rerun.url} {hold}", file=sys.stderr)
            with contextlib.suppress(KeyboardInterrupt):
                time.sleep(self.hold_s if math.isfinite(self.hold_s) else 1e9)


def _check(args: argparse.Namespace) -> None:
    speed = getattr(args, "speed", None)
    if speed is not None and not (math.isfinite(speed) and speed >= 0):
        raise UsageError(f"--speed must be >= 0 (0: unpaced), got {speed}")
    if args.view_hold is not None and not (args.view_hold >= 0):
        raise UsageError(f"--view-hold must be >= 0 s, got {args.view_hold}")
    if (args.view or args.view_save) and args.view_port == args.view_grpc_port:
        raise UsageError("--view-port and --view-grpc-port must differ")
    if args.view_save is not None and args.view_save.suffix != ".rrd":
        raise UsageError(f"--view-save must end in .rrd, got {str(args.view_save)!r}")
    for path in (args.view_save, args.animate):
        if path is not None and not path.parent.is_dir() and str(path.parent) != "":
            raise UsageError(f"cannot write {path}: no folder {path.parent}")


def check_view_options(args: argparse.Namespace) -> None:
    """Every viewer option checked, nothing opened: a :class:`UsageError` (one line) for a bad one.

    For commands that must refuse bad arguments before any work starts (creating
    their output folder included); :func:`open_view` runs the same checks.
    """
    if not view_requested(args):
        if getattr(args, "speed", None) is not None:
            raise UsageError("--speed paces a watched run: give --view (or --animate) too")
        return
    _check(args)
    if args.animate is not None:
        from tilenet.viewer.animation import AnimationError, check_animation_path

        try:
            check_animation_path(args.animate)
        except AnimationError as exc:
            raise UsageError(str(exc)) from None


def open_view(args: argparse.Namespace, *, title: str) -> LiveView | None:
    """The view the options ask for (None if none); :class:`UsageError` for bad ones.

    Builds the Rerun backend first (``--view``: serves the page, printed to
    stderr), then the animation; raises UsageError naming the extra if
    ``rerun-sdk`` or matplotlib is missing.
    """
    check_view_options(args)
    if not view_requested(args):
        return None
    backends: list[ViewBackend] = []
    rerun = anim = None
    if args.animate is not None:
        from tilenet.viewer.animation import AnimationBackend, AnimationError

        try:
            anim = AnimationBackend(args.animate, title=title)
        except (AnimationError, ImportError) as exc:
            raise UsageError(str(exc)) from None
        backends.append(anim)
    if args.view or args.view_save:
        rerun = _rerun_backend(args, title)
        backends.insert(0, rerun)
    if not backends:
        backends.append(NullBackend())  # --view-record alone
    backend: ViewBackend = backends[0] if len(backends) == 1 else FanoutBackend(*backends)
    speed = getattr(args, "speed", None)
    if speed is None and args.view:
        speed = 1.0
    pacer = WallClockPacer(speed) if speed else None
    hold = args.view_hold
    if hold is None:
        hold = math.inf if args.view and sys.stdin.isatty() else 0.0
    return LiveView(Scene(backend), rerun=rerun, animation=anim, pacer=pacer, hold_s=hold)


def _rerun_backend(args: argparse.Namespace, title: str) -> Any:
    from tilenet.viewer.rerun_backend import RerunBackend, ViewerUnavailable

    try:
        backend = RerunBackend(
            serve=bool(args.view),
            save=args.view_save,
            grpc_port=args.view_grpc_port,
            web_port=args.view_port,
            name=title,
        )
    except ViewerUnavailable as exc:
        raise UsageError(str(exc)) from None
    except (OSError, RuntimeError) as exc:
        raise UsageError(f"cannot start the viewer: {exc}") from None
    if backend.url is not None:
        print(f"viewer: open {backend.url}", file=sys.stderr, flush=True)
    return backend
