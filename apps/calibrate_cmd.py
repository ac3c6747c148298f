"""``tilenet calibrate``: register the motion-capture frame to the array frame.

A marker (or a small rigid body, ``--object-id``) is put in turn on the
end-effector centre of known tiles at the neutral pose; the tracker's position
of it is averaged at each (the samples of the first :data:`STILL_AFTER_S` s after
Enter are skipped: the marker may still be moving)
— or read from a ``--points`` TOML file of positions measured before — and
:func:`tilenet.tracking.calibration.calibrate` fits the rigid transform
``array_from_mocap``. The fit residual is printed; a fit whose RMS residual is
above ``--max-residual`` is not written. The JSON written is what
``tilenet run --calibration FILE`` (and a ``natnet://…?calibration=FILE`` URL)
reads.

Known points: tile (r, c)'s centre in the array frame
(:meth:`tilenet.geometry.ArrayGeometry.tile_centre`, mm) at height
``--marker-height`` (default the neutral end-effector height, r = 90 mm).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from apps.array_args import add_tile_option, fail, grid_size
from apps.cli import UsageError, add_command
from apps.exit_codes import EXIT_FAILED, EXIT_OK, EXIT_UNREACHABLE, epilog
from apps.runner import run_async
from apps.values import input_file, integer, number, output_file
from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.geometry import ArrayGeometry, ConfigError, load_array_geometry, read_toml
from tilenet.tracking import ObjectTracker, TrackingError, tracker_from_url
from tilenet.tracking.calibration import CalibrationResult, calibrate

#: Seconds after Enter before samples count: the hand that placed the marker is away.
STILL_AFTER_S = 0.25

DESCRIPTION = """\
Register the motion-capture frame to the array frame: put a marker on the
centre of known tiles in turn (each at the neutral pose), and the fitted
mocap-to-array transform is written to --out, where tilenet run --calibration
reads it. The residual of the fit is printed; a fit worse than --max-residual
is not written.

With --tracker, the command asks for each tile in turn on stderr ("put the
marker on tile (0, 0), then press Enter") and averages --samples positions of
rigid body --object-id. With --points FILE the positions come from a TOML file
measured before:

  [[point]]
  tile = [0, 0]
  mocap_mm = [812.0, -301.5, 95.0]    # Z-up millimetres, as the tracker reports

Tiles: --tile R,C (repeatable; at least 2 for --mode 2d, 3 for 3d), default the
four corner tiles of --array.

Examples:
  tilenet calibrate --tracker natnet://192.0.2.10 --object-id 9 --array 4x4 \\
      --out calibration.json
  tilenet calibrate --points measured.toml --array 4x4 --out calibration.json
  tilenet run --port /dev/ttyACM0 --tracker natnet://192.0.2.10 \\
      --calibration calibration.json --target 150.5,-110.5
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "calibrate",
        help="fit the mocap → array transform from markers on known tiles (for run --calibration)",
        description=DESCRIPTION,
        epilog=epilog(
            ok="the transform was fitted and written",
            failed="the fit is worse than --max-residual (nothing written)",
            uses=(EXIT_OK, EXIT_FAILED, EXIT_UNREACHABLE, 130, 143),
        ),
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--tracker", metavar="URL", help="natnet://HOST[:PORT]: the marker's rigid body is tracked"
    )
    src.add_argument(
        "--points", type=input_file, metavar="FILE", help="TOML file of measured marker positions"
    )
    p.add_argument(
        "--object-id",
        type=integer(0, 2**31 - 1),
        default=1,
        metavar="N",
        help="the marker's rigid-body id (1)",
    )
    p.add_argument(
        "--array", default="2x2", metavar="RxC|FILE", help="array size or geometry TOML (2x2)"
    )
    add_tile_option(
        p,
        "--tile",
        repeat=True,
        help="a tile the marker is put on (repeatable; default the corners)",
    )
    p.add_argument(
        "--marker-height",
        type=number(-1000.0, 1000.0, unit="mm", what="a height"),
        default=NEUTRAL_POSE[2],
        metavar="MM",
        help=f"the marker centre's z, mm, array frame (default {NEUTRAL_POSE[2]:g})",
    )
    p.add_argument(
        "--samples",
        type=integer(1, 100_000),
        default=120,
        metavar="N",
        help="tracker samples averaged per tile (120, 1 s of Motive)",
    )
    p.add_argument("--mode", choices=("2d", "3d"), default="2d", help="rotation about z only (2d)")
    p.add_argument(
        "--max-residual",
        type=number(0.0, 1000.0, lo_open=True, unit="mm", what="a distance"),
        default=5.0,
        metavar="MM",
        help="refuse a fit whose RMS residual is above MM (default 5)",
    )
    p.add_argument(
        "--timeout",
        type=number(0.0, 1e4, lo_open=True, unit="s", what="a time"),
        default=10.0,
        metavar="S",
        help="give up waiting for the tracker after S seconds per tile (10)",
    )
    p.add_argument(
        "--out",
        type=output_file,
        default=Path("calibration.json"),
        metavar="FILE",
        help="where to write it (calibration.json)",
    )
    p.set_defaults(func=run)


def _geometry(text: str) -> ArrayGeometry:
    try:
        rows, cols = grid_size(text)
        return ArrayGeometry(rows=rows, cols=cols)
    except argparse.ArgumentTypeError as exc:
        if not Path(text).is_file():
            raise UsageError(f"--array: {exc} (or an existing geometry TOML file)") from None
    try:
        return load_array_geometry(text)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


def _tiles(args: argparse.Namespace, geom: ArrayGeometry) -> list[TileIndex]:
    rows, cols = geom.rows, geom.cols
    tiles = list(dict.fromkeys(args.tile)) or list(
        dict.fromkeys([(0, 0), (0, cols - 1), (rows - 1, 0), (rows - 1, cols - 1)])
    )
    for t in tiles:
        if not (t[0] < rows and t[1] < cols):
            raise UsageError(f"--tile {t[0]},{t[1]} is outside the {rows}x{cols} array")
    need = 2 if args.mode == "2d" else 3
    if len(tiles) < need:
        raise UsageError(
            f"--mode {args.mode} needs at least {need} distinct tiles, got {len(tiles)}"
        )
    return tiles


def _read_points(path: Path) -> dict[TileIndex, tuple[float, float, float]]:
    """``[[point]] tile = [r, c], mocap_mm = [x, y, z]`` entries of a TOML file."""
    try:
        data = read_toml(path)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    entries = data.get("point")
    if not isinstance(entries, list) or not entries:
        raise UsageError(f"{path}: expected [[point]] tables with tile and mocap_mm")
    out: dict[TileIndex, tuple[float, float, float]] = {}
    for i, e in enumerate(entries):
        tile, pos = (e.get("tile"), e.get("mocap_mm")) if isinstance(e, dict) else (None, None)
        ok_tile = (
            isinstance(tile, list) and len(tile) == 2 and all(isinstance(v, int) for v in tile)
        )
        ok_pos = (
            isinstance(pos, list)
            and len(pos) == 3
            and all(isinstance(v, int | float) and np.isfinite(v) for v in pos)
        )
        if not (ok_tile and ok_pos):
            raise UsageError(
                f"{path}: point {i + 1}: expected tile = [ROW, COL] (integers) and "
                f"mocap_mm = [X, Y, Z] (finite numbers), got {e!r}"
            )
        assert isinstance(tile, list)
        assert isinstance(pos, list)
        out[(tile[0], tile[1])] = (float(pos[0]), float(pos[1]), float(pos[2]))
    return out


def run(args: argparse.Namespace) -> int:
    geom = _geometry(args.array)
    if args.points is not None:
        measured = _read_points(args.points)
        if not args.tile:
            args.tile = list(measured)  # the tiles the file has points for
        tiles = _tiles(args, geom)
        missing = [t for t in tiles if t not in measured]
        if missing:
            raise UsageError(f"{args.points}: no point for tile {missing[0]}")
    else:
        tiles = _tiles(args, geom)
        if "calibration=" in args.tracker:
            raise UsageError("drop calibration= from --tracker: calibrate measures Motive's frame")
        try:
            tracker = tracker_from_url(args.tracker, object_id=args.object_id)
        except TrackingError as exc:
            raise UsageError(str(exc)) from None
        try:
            measured = run_async(lambda: _measure(tracker, tiles, args))
        except (TrackingError, OSError) as exc:
            return fail("calibrate", f"{args.tracker}: {exc}", EXIT_UNREACHABLE)
        except TimeoutError:
            return fail(
                "calibrate",
                f"no sample of rigid body {args.object_id} from {args.tracker} within "
                f"{args.timeout:g} s: is Motive streaming to this host, and is the id right?",
                EXIT_UNREACHABLE,
            )
    return _fit_and_write(args, geom, tiles, measured)


async def _measure(
    tracker: ObjectTracker, tiles: list[TileIndex], args: argparse.Namespace
) -> dict[TileIndex, tuple[float, float, float]]:
    """Ask for the marker on each tile in turn; average its tracked position there."""
    loop = asyncio.get_running_loop()
    lines = _StdinLines()
    out: dict[TileIndex, tuple[float, float, float]] = {}
    async with tracker:
        for tile in tiles:
            print(
                f"put the marker on tile {tile} (neutral pose), then press Enter",
                file=sys.stderr,
                flush=True,
            )
            if not await lines.next_line():
                raise UsageError("stdin closed before every tile was measured")
            async with asyncio.timeout(args.timeout):
                p = await _average_after(tracker, args.samples, loop.time() + STILL_AFTER_S)
            out[tile] = (float(p[0]), float(p[1]), float(p[2]))
            print(
                f"tile {tile}: marker at ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm (mocap frame)",
                file=sys.stderr,
                flush=True,
            )
    return out


async def _average_after(tracker: ObjectTracker, n: int, since: float) -> npt.NDArray[np.float64]:
    """Mean position (mm, the tracker's frame) of the next ``n`` valid samples that
    arrived at loop time ``since`` or later: none from while the marker was carried."""
    got: list[tuple[float, float, float]] = []
    while len(got) < n:
        sample = await tracker.sample()
        if sample.valid and sample.time >= since:
            got.append(sample.position)
    mean: npt.NDArray[np.float64] = np.asarray(got, dtype=np.float64).mean(axis=0)
    return mean


class _StdinLines:
    """Lines of stdin, awaited on the event loop (a thread blocked in ``readline`` would
    keep the process alive after Ctrl-C)."""

    def __init__(self) -> None:
        self.fd = sys.stdin.fileno()
        self.buffer = b""
        self.eof = False

    async def next_line(self) -> bool:
        """Wait for the next line; False at end of input."""
        while b"\n" not in self.buffer and not self.eof:
            await self._readable()
            chunk = os.read(self.fd, 4096)
            self.eof = not chunk
            self.buffer += chunk
        if not self.buffer:
            return False
        _, _, self.buffer = self.buffer.partition(b"\n")
        return True

    async def _readable(self) -> None:
        loop = asyncio.get_running_loop()
        ready: asyncio.Future[None] = loop.create_future()

        def wake() -> None:
            if not ready.done():
                ready.set_result(None)

        try:
            loop.add_reader(self.fd, wake)
        except (OSError, ValueError, NotImplementedError):
            return  # a regular file (epoll refuses it) is always ready
        try:
            await ready
        finally:
            loop.remove_reader(self.fd)


def _fit_and_write(
    args: argparse.Namespace,
    geom: ArrayGeometry,
    tiles: list[TileIndex],
    measured: dict[TileIndex, tuple[float, float, float]],
) -> int:
    mocap = np.array([measured[t] for t in tiles])
    known = np.array([(*geom.tile_centre(*t), args.marker_height) for t in tiles])
    try:
        result: CalibrationResult = calibrate(mocap, known, mode=args.mode)
    except TrackingError as exc:
        raise UsageError(f"cannot fit: {exc}") from None
    for t, r in zip(tiles, result.residuals_mm, strict=True):
        print(f"  tile {t}: residual {r:.2f} mm")
    yaw = np.degrees(result.array_from_mocap.yaw)
    shift = result.array_from_mocap.translation
    print(
        f"fit ({args.mode}, {len(tiles)} points): rms {result.rms_mm:.2f} mm, max "
        f"{result.max_mm:.2f} mm; yaw {yaw:.2f}°, translation "
        f"({shift[0]:.1f}, {shift[1]:.1f}, {shift[2]:.1f}) mm"
    )
    if result.rms_mm > args.max_residual:
        print(
            f"not written: rms {result.rms_mm:.2f} mm > --max-residual {args.max_residual:g} mm "
            "(a marker on the wrong tile, or tiles not at the neutral pose?)"
        )
        return EXIT_FAILED
    result.save(args.out)
    print(f"wrote {args.out}: use tilenet run --calibration {args.out}")
    return EXIT_OK
