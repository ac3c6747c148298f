"""What the controller asks of every tile on one tick, as plain values.

The controller never does I/O: each step returns a :class:`CommandSet`, and the
coordinator turns the tiles whose command changed into wire messages
(``SetPose``/``StagePose`` + ``Commit`` for :class:`Move`, ``Hold``,
``Vibrate``). Per tile the command is one of

* :class:`Move` — go to ``pose`` (δ rad array frame, φ rad polar angle of O_E,
  r mm), with ``saturate`` asking the tile to reduce an out-of-reach φ;
* :class:`Hold` — stop where you are (the tile holds its measured angles);
* :class:`Vibrate` — oscillate about ``pose`` (r ± ``amplitude_mm`` at
  ``frequency_hz``); the tile must be at ``pose`` first.

A set is stored as arrays (``poses`` (rows, cols, 3), ``kinds`` (rows, cols))
so a 32×32 step stays cheap; :meth:`CommandSet.command` and
:meth:`CommandSet.items` give the per-tile values. :func:`compose` makes one
set from the parts of several controllers (several objects on one array).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from tilenet.aliases import NEUTRAL_POSE, Pose, TileIndex

__all__ = [
    "CommandKind",
    "CommandSet",
    "Hold",
    "Move",
    "TileCommand",
    "Vibrate",
    "compose",
]

FloatArray = npt.NDArray[np.float64]

#: Poses closer than this (rad or mm, per component) are the same command.
POSE_TOLERANCE = 1e-9


class CommandKind(IntEnum):
    MOVE = 0
    HOLD = 1
    VIBRATE = 2


@dataclass(frozen=True, slots=True)
class Move:
    """Go to ``pose`` = (δ rad array frame, φ rad, r mm)."""

    pose: Pose
    saturate: bool


@dataclass(frozen=True, slots=True)
class Hold:
    """Hold the current (measured) pose."""


@dataclass(frozen=True, slots=True)
class Vibrate:
    """Oscillate r about ``pose`` by ± ``amplitude_mm`` at ``frequency_hz``."""

    pose: Pose
    amplitude_mm: float
    frequency_hz: float
    saturate: bool


TileCommand = Move | Hold | Vibrate


@dataclass(frozen=True, eq=False, slots=True)
class CommandSet:
    """Every tile's command for one tick.

    ``poses`` (rows, cols, 3): (δ rad array frame, φ rad, r mm) per tile — the
    pose a MOVE goes to and a VIBRATE oscillates about; ignored for HOLD.
    ``kinds`` (rows, cols) int8 of :class:`CommandKind`. ``label`` says why, for
    logs (e.g. ``"TILE(0,0)→INTER_TILE((0,0),(0,1))"``, ``"centring"``).
    Arrays are read-only: a set may be shared between ticks.
    """

    poses: FloatArray
    kinds: npt.NDArray[np.int8]
    saturate: bool
    label: str
    vibrate_amplitude_mm: float = 0.0
    vibrate_frequency_hz: float = 0.0

    def __post_init__(self) -> None:
        if self.poses.ndim != 3 or self.poses.shape[2] != 3:
            raise ValueError(f"poses must have shape (rows, cols, 3), got {self.poses.shape}")
        if self.kinds.shape != self.poses.shape[:2]:
            raise ValueError(
                f"kinds must have shape {self.poses.shape[:2]}, got {self.kinds.shape}"
            )
        self.poses.flags.writeable = False
        self.kinds.flags.writeable = False

    # -- construction ----------------------------------------------------------------

    @classmethod
    def move(cls, poses: npt.ArrayLike, *, saturate: bool, label: str) -> CommandSet:
        """Every tile moves to its pose in ``poses`` (rows, cols, 3)."""
        p = np.array(poses, dtype=np.float64)
        return cls(p, np.zeros(p.shape[:2], dtype=np.int8), saturate, label)

    @classmethod
    def hold(cls, shape: tuple[int, int], *, label: str = "hold") -> CommandSet:
        """Every tile holds (poses are NaN: there is no target)."""
        p = np.full((*shape, 3), np.nan)
        return cls(p, np.full(shape, CommandKind.HOLD, dtype=np.int8), False, label)

    def vibrating(self, amplitude_mm: float, frequency_hz: float, *, label: str) -> CommandSet:
        """The same poses, every MOVE tile vibrating about its pose."""
        kinds = np.where(self.kinds == CommandKind.MOVE, CommandKind.VIBRATE, self.kinds)
        return CommandSet(
            self.poses,
            kinds.astype(np.int8),
            self.saturate,
            label,
            float(amplitude_mm),
            float(frequency_hz),
        )

    # -- reading -----------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.kinds.shape
        return (int(rows), int(cols))

    def command(self, row: int, col: int) -> TileCommand:
        """Tile (row, col)'s command as a plain value."""
        kind = CommandKind(int(self.kinds[row, col]))
        if kind is CommandKind.HOLD:
            return Hold()
        d, p, r = (float(v) for v in self.poses[row, col])
        if kind is CommandKind.MOVE:
            return Move((d, p, r), self.saturate)
        return Vibrate(
            (d, p, r), self.vibrate_amplitude_mm, self.vibrate_frequency_hz, self.saturate
        )

    def items(self) -> Iterator[tuple[TileIndex, TileCommand]]:
        """Every tile with its command, row-major."""
        rows, cols = self.shape
        for r in range(rows):
            for c in range(cols):
                yield (r, c), self.command(r, c)

    def tiles_of(self, kind: CommandKind) -> list[TileIndex]:
        return [(int(r), int(c)) for r, c in np.argwhere(self.kinds == kind)]

    def changed_tiles(self, previous: CommandSet | None) -> list[TileIndex]:
        """Tiles whose command differs from ``previous`` (all tiles if None), row-major."""
        if previous is None:
            return [(r, c) for r in range(self.shape[0]) for c in range(self.shape[1])]
        if previous is self:
            return []
        if previous.shape != self.shape:
            raise ValueError(f"command sets differ in shape: {previous.shape} vs {self.shape}")
        changed = self.kinds != previous.kinds
        posed = self.kinds != CommandKind.HOLD
        diff = np.abs(self.poses - previous.poses)
        moved = np.any(~(diff <= POSE_TOLERANCE), axis=-1) & posed
        changed |= moved
        if self.saturate != previous.saturate:
            changed |= posed
        if (self.vibrate_amplitude_mm, self.vibrate_frequency_hz) != (
            previous.vibrate_amplitude_mm,
            previous.vibrate_frequency_hz,
        ):
            changed |= self.kinds == CommandKind.VIBRATE
        return [(int(r), int(c)) for r, c in np.argwhere(changed)]

    def with_poses(self, poses: FloatArray, *, label: str | None = None) -> CommandSet:
        """The same kinds with other poses (e.g. after material saturation)."""
        return CommandSet(
            np.array(poses, dtype=np.float64),
            self.kinds.copy(),
            self.saturate,
            self.label if label is None else label,
            self.vibrate_amplitude_mm,
            self.vibrate_frequency_hz,
        )


def compose(
    shape: tuple[int, int],
    parts: Sequence[tuple[CommandSet, Iterable[TileIndex]]],
    *,
    saturate: bool,
    label: str,
) -> CommandSet:
    """One command set from several: each ``(commands, tiles)`` part gives its
    commands on its ``tiles`` (which no other part names); every other tile goes
    to :data:`~tilenet.aliases.NEUTRAL_POSE`. The vibration of the first part
    with a vibrating tile applies to every vibrating tile.
    """
    poses = np.empty((*shape, 3))
    poses[...] = NEUTRAL_POSE
    kinds = np.zeros(shape, dtype=np.int8)
    amplitude = frequency = 0.0
    claimed: set[TileIndex] = set()
    for cmds, tiles in parts:
        if cmds.shape != shape:
            raise ValueError(f"command sets differ in shape: {cmds.shape} vs {shape}")
        for t in tiles:
            if t in claimed:
                raise ValueError(f"tile {t} is given by two parts")
            claimed.add(t)
            kinds[t] = cmds.kinds[t]
            poses[t] = cmds.poses[t]
            if kinds[t] == CommandKind.VIBRATE and amplitude == frequency == 0.0:
                amplitude, frequency = cmds.vibrate_amplitude_mm, cmds.vibrate_frequency_hz
    return CommandSet(poses, kinds, saturate, label, amplitude, frequency)
