"""``tilenet view RECORDING``: replay a run recording in the viewer, or animate it.

Reads a run recording — JSON lines (``tilenet run --record x.jsonl``,
``tilenet sim run``'s ``run.jsonl``) or MCAP (``--record x.mcap``, the
``mcap`` extra) — and shows the same picture as the live ``--view`` did: the
records go through the same scene (``docs/viewer.md``)::

    tilenet view out/sim/run.jsonl                       # serve the web viewer, print its address
    tilenet view out/sim/run.jsonl --save run.rrd        # a Rerun file (rerun run.rrd)
    tilenet view out/sim/run.jsonl --animate cube.gif    # an animation (no viewer needed)
    tilenet view out/sim/run.jsonl --frame end.png       # a still of the end (--frame-at S)
    tilenet view out/sim/run.jsonl --screenshot view.png # the viewer's page, by headless Chromium

Recordings of simulated runs watched with ``--view``/``--animate`` (or
``--view-record``) also hold the plates at the pose rate, the objects at the
tracker rate and the sheet; others show the plates from the coordinator's state
polls.

Exit status: 0 done; 1 the screenshot stayed blank; 2 bad arguments, an unreadable
recording or a missing extra.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Any

from apps.cli import UsageError, add_command
from apps.exit_codes import epilog
from apps.view_args import tcp_port

EXIT_OK = 0


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "view",
        help="replay a run recording in the viewer, or animate it",
        doc=__doc__,
        epilog=epilog(uses=(0, 130)),
    )
    p.add_argument("recording", type=Path, help="a run recording (.jsonl or .mcap)")
    p.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording")
    p.add_argument("--no-serve", action="store_true", help="do not serve the web viewer")
    p.add_argument("--port", type=tcp_port, default=9090, help="web viewer's port (9090)")
    p.add_argument("--grpc-port", type=tcp_port, default=9876, help="its data port (9876)")
    p.add_argument("--animate", type=Path, metavar="OUT.gif", help="write an animation (.gif/.mp4)")
    p.add_argument("--fps", type=float, default=8.0, help="animation frames per second (8)")
    p.add_argument(
        "--anim-speed", type=float, default=2.0, help="run seconds per animation second (2)"
    )
    p.add_argument(
        "--frame", type=Path, metavar="OUT.png", help="write a still of the run's end (matplotlib)"
    )
    p.add_argument(
        "--frame-at",
        type=float,
        default=None,
        metavar="S",
        help="the still at S s from the run's first record instead",
    )
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="PNG",
        help="save the served viewer's page as seen by headless Chromium, then exit",
    )
    p.add_argument(
        "--screenshot-timeout",
        type=float,
        default=300.0,
        metavar="S",
        help="give up on a drawn page after S s (300)",
    )
    p.add_argument(
        "--hold",
        type=float,
        default=None,
        metavar="S",
        help="keep serving S s (default: until Ctrl-C on a terminal, else exit)",
    )
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    for name in ("fps", "anim_speed"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be > 0, got {value}")
    if not (math.isfinite(args.screenshot_timeout) and args.screenshot_timeout > 0):
        raise UsageError(f"--screenshot-timeout must be > 0 s, got {args.screenshot_timeout}")
    if args.hold is not None and not args.hold >= 0:
        raise UsageError(f"--hold must be >= 0 s, got {args.hold}")
    if args.port == args.grpc_port:
        raise UsageError("--port and --grpc-port must differ")
    if args.screenshot is not None and args.no_serve:
        raise UsageError("--screenshot needs the served viewer: drop --no-serve")
    if args.save is not None and args.save.suffix != ".rrd":
        raise UsageError(f"--save must end in .rrd, got {str(args.save)!r}")
    _check_frame(args)
    for path in (args.save, args.animate, args.screenshot, args.frame):
        if path is not None and str(path.parent) and not path.parent.is_dir():
            raise UsageError(f"cannot write {path}: no folder {path.parent}")


def _check_frame(args: argparse.Namespace) -> None:
    if args.frame is not None and args.frame.suffix.lower() != ".png":
        raise UsageError(f"--frame must end in .png, got {str(args.frame)!r}")
    if args.frame_at is not None and not (math.isfinite(args.frame_at) and args.frame_at >= 0):
        raise UsageError(f"--frame-at must be >= 0 s, got {args.frame_at}")
    if args.frame_at is not None and args.frame is None:
        raise UsageError("--frame-at needs --frame OUT.png")


def _drawn(args: argparse.Namespace, title: str) -> list[Any]:
    """The matplotlib backends asked for: the animation, the still."""
    from tilenet.viewer.animation import AnimationBackend, AnimationError, FrameBackend

    out: list[Any] = []
    try:
        if args.animate is not None:
            out.append(
                AnimationBackend(args.animate, fps=args.fps, speed=args.anim_speed, title=title)
            )
        if args.frame is not None:
            out.append(FrameBackend(args.frame, at_s=args.frame_at, title=title))
    except (AnimationError, ImportError) as exc:
        raise UsageError(str(exc)) from None
    return out


def _backends(args: argparse.Namespace, title: str) -> tuple[Any, list[Any]]:
    """(Rerun backend or None, the matplotlib backends)."""
    rerun = None
    drawn = _drawn(args, title)
    serve = not args.no_serve and (not drawn or args.screenshot is not None)
    if serve or args.save is not None:
        from tilenet.viewer.rerun_backend import RerunBackend, ViewerUnavailable

        try:
            rerun = RerunBackend(
                serve=serve,
                save=args.save,
                grpc_port=args.grpc_port,
                web_port=args.port,
                name=title,
            )
        except ViewerUnavailable as exc:
            raise UsageError(str(exc)) from None
        except (OSError, RuntimeError) as exc:
            raise UsageError(f"cannot start the viewer: {exc}") from None
    return rerun, drawn


def run(args: argparse.Namespace) -> int:
    from tilenet.viewer.entities import FanoutBackend, ViewBackend
    from tilenet.viewer.records import RecordingError, read_recording
    from tilenet.viewer.scene import Scene

    _check(args)
    try:
        header, records = read_recording(args.recording)
    except (RecordingError, ImportError) as exc:
        raise UsageError(str(exc)) from None
    rerun, drawn = _backends(args, args.recording.name)
    parts: list[ViewBackend] = [b for b in (rerun, *drawn) if b is not None]
    if not parts:
        raise UsageError("nothing to do: give --save, --animate or --frame with --no-serve")
    scene = Scene(parts[0] if len(parts) == 1 else FanoutBackend(*parts))
    scene.handle(header)
    n = scene.handle_all(records)
    scene.close()
    print(f"tilenet view: {n} records of {args.recording}, {scene.now:.1f} s", file=sys.stderr)
    if args.save is not None:
        print(f"tilenet view: wrote {args.save}", file=sys.stderr)
    for b in drawn:
        if b.written is not None:
            print(f"tilenet view: wrote {b.written}", file=sys.stderr)
    if rerun is not None and rerun.url is not None:
        return _serve(args, rerun.url)
    return EXIT_OK


def _serve(args: argparse.Namespace, url: str) -> int:
    import time

    print(f"viewer: open {url}", file=sys.stderr, flush=True)
    if args.screenshot is not None:
        from tilenet.viewer.browser import BrowserError, screenshot

        try:
            screenshot(url, args.screenshot, timeout_s=args.screenshot_timeout)
        except BrowserError as exc:
            print(f"tilenet view: screenshot: {exc}", file=sys.stderr)
            return 1
        print(f"tilenet view: wrote {args.screenshot}", file=sys.stderr)
        return EXIT_OK
    hold = args.hold if args.hold is not None else (math.inf if sys.stdin.isatty() else 0.0)
    if hold > 0:
        with contextlib.suppress(KeyboardInterrupt):
            time.sleep(hold if math.isfinite(hold) else 1e9)
    return EXIT_OK
