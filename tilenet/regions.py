"""Surface regions of a tile array and point → region lookup.

The surface of an N×M array is cut, in the array frame's XY plane, into three
kinds of region (paper, "Regions and Path Planning"):

* ``TILE`` — the E_W × E_W square over a tile's base centre (its end-effector);
* ``INTER_TILE`` — the material strip between two edge neighbours: between their
  facing edges (D − E_W long) and E_W wide along the edge;
* ``CENTRE`` — the (D − E_W)² square between four tiles.

Theory of operation: along each axis the surface alternates a tile interval
(E_W wide) and a gap (D − E_W wide). A region is the product of one interval
per axis, so regions sit on a *doubled lattice*: region ``(i, j)`` has
``i = 2·row`` over a tile row and ``2·row + 1`` over the gap south of it, the
same for ``j`` and columns. Parity gives the kind (even/even TILE, odd/odd
CENTRE, mixed INTER_TILE) and edge adjacency is the lattice's 4-neighbourhood;
regions that meet only at a corner (TILE and CENTRE, two strips) are not
adjacent. Point lookup is then two floor divisions.

Boundaries: tile intervals are closed, gaps open, so a point on a boundary
belongs to the region of higher precedence TILE > INTER_TILE > CENTRE. The
array's outline is the outer edges of the outer tiles; a point outside it is
off the array (``None``). Regions are static: they do not follow the plates
when they tilt (the paper's stated limitation).

Units: mm, array frame (x east, y north, origin at the array centre).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from tilenet.aliases import TileIndex
from tilenet.geometry import ArrayGeometry

__all__ = [
    "Region",
    "RegionError",
    "RegionId",
    "RegionKind",
    "RegionPartition",
    "UnknownRegionError",
]


class RegionKind(StrEnum):
    TILE = "TILE"
    INTER_TILE = "INTER_TILE"
    CENTRE = "CENTRE"


class RegionError(ValueError):
    """Base of the errors about regions, their ids and their adjacency."""


class UnknownRegionError(RegionError, KeyError):
    """A region id that is malformed or does not exist on this array.

    ``region`` is what arrived (id or text); ``expected`` says what would have
    been accepted.
    """

    def __init__(self, region: object, expected: str) -> None:
        self.region = region
        self.expected = expected
        super().__init__(f"unknown region {region!s}: expected {expected}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


_TILE_RE = re.compile(r"^TILE\((\d+),(\d+)\)$")
_CENTRE_RE = re.compile(r"^CENTRE\((\d+),(\d+)\)$")
_STRIP_RE = re.compile(r"^INTER_TILE\(\((\d+),(\d+)\),\((\d+),(\d+)\)\)$")


@dataclass(frozen=True, slots=True, order=True, repr=False)
class RegionId:
    """A region's stable identity: its doubled-lattice coordinates ``(i, j)``.

    Text form (``str()`` / :meth:`parse`, used in logs and config files):
    ``TILE(r,c)``, ``INTER_TILE((r,c),(r,c+1))`` or ``INTER_TILE((r,c),(r+1,c))``
    (tiles in row-major order), and ``CENTRE(r,c)`` for the centre south-east of
    tile (r, c).
    """

    i: int
    j: int

    @classmethod
    def tile(cls, row: int, col: int) -> RegionId:
        return cls(2 * row, 2 * col)

    @classmethod
    def centre(cls, row: int, col: int) -> RegionId:
        """The centre region south-east of tile (row, col)."""
        return cls(2 * row + 1, 2 * col + 1)

    @classmethod
    def inter_tile(cls, a: TileIndex, b: TileIndex) -> RegionId:
        """The strip between edge neighbours ``a`` and ``b`` (either order)."""
        (r0, c0), (r1, c1) = sorted((a, b))
        if (r1 - r0, c1 - c0) not in ((0, 1), (1, 0)):
            raise UnknownRegionError(
                f"INTER_TILE(({a[0]},{a[1]}),({b[0]},{b[1]}))",
                "two edge-neighbouring tiles (row or col differ by 1)",
            )
        return cls(r0 + r1, c0 + c1)

    @classmethod
    def parse(cls, text: str) -> RegionId:
        """The id written as ``str(region_id)`` (spaces are ignored)."""
        compact = "".join(text.split())
        if m := _TILE_RE.match(compact):
            return cls.tile(int(m[1]), int(m[2]))
        if m := _CENTRE_RE.match(compact):
            return cls.centre(int(m[1]), int(m[2]))
        if m := _STRIP_RE.match(compact):
            return cls.inter_tile((int(m[1]), int(m[2])), (int(m[3]), int(m[4])))
        raise UnknownRegionError(
            text, "TILE(r,c), INTER_TILE((r,c),(r,c+1)), INTER_TILE((r,c),(r+1,c)) or CENTRE(r,c)"
        )

    @property
    def kind(self) -> RegionKind:
        odd = (self.i & 1) + (self.j & 1)
        return (RegionKind.TILE, RegionKind.INTER_TILE, RegionKind.CENTRE)[odd]

    @property
    def tiles(self) -> tuple[TileIndex, ...]:
        """The tiles this region touches, row-major: 1 (TILE), 2 (strip) or 4 (CENTRE)."""
        rows = (self.i // 2,) if self.i % 2 == 0 else (self.i // 2, self.i // 2 + 1)
        cols = (self.j // 2,) if self.j % 2 == 0 else (self.j // 2, self.j // 2 + 1)
        return tuple((r, c) for r in rows for c in cols)

    def lattice_neighbours(self) -> tuple[RegionId, ...]:
        """The four edge neighbours on the unbounded lattice (N, S, W, E)."""
        i, j = self.i, self.j
        return (RegionId(i - 1, j), RegionId(i + 1, j), RegionId(i, j - 1), RegionId(i, j + 1))

    def is_adjacent(self, other: RegionId) -> bool:
        """True when the two regions share an edge (not just a corner)."""
        return abs(self.i - other.i) + abs(self.j - other.j) == 1

    def __repr__(self) -> str:
        return f"RegionId.parse({str(self)!r})"

    def __str__(self) -> str:
        t = self.tiles
        match self.kind:
            case RegionKind.TILE:
                return f"TILE({t[0][0]},{t[0][1]})"
            case RegionKind.CENTRE:
                return f"CENTRE({t[0][0]},{t[0][1]})"
            case _:
                (a, b), (c, d) = t
                return f"INTER_TILE(({a},{b}),({c},{d}))"


@dataclass(frozen=True, slots=True)
class Region:
    """One region: its id, kind, the tiles it touches and where it lies.

    ``bounds`` is ``(x_min, x_max, y_min, y_max)`` and ``centre`` ``(x, y)``, mm,
    array frame.
    """

    id: RegionId
    kind: RegionKind
    tiles: tuple[TileIndex, ...]
    bounds: tuple[float, float, float, float]
    centre: tuple[float, float]

    @property
    def size(self) -> tuple[float, float]:
        """(width along x, height along y), mm."""
        x0, x1, y0, y1 = self.bounds
        return (x1 - x0, y1 - y0)

    def contains(self, x: float, y: float) -> bool:
        """Whether (x, y) lies in the closed bounds (shared edges count for both)."""
        x0, x1, y0, y1 = self.bounds
        return x0 <= x <= x1 and y0 <= y <= y1


class RegionPartition:
    """The regions of one array and the point → region lookup.

    Built from an :class:`ArrayGeometry` (pitch D = ``spacing``, E_W =
    ``tile.effector_width``). Iterating yields region ids in lattice row-major
    order, which is also the order the planning graph is built in (so ties in
    path costs are broken the same way on every run).
    """

    def __init__(self, geometry: ArrayGeometry) -> None:
        self.geometry = geometry
        self.rows = geometry.rows
        self.cols = geometry.cols
        self.pitch = geometry.spacing
        self.effector_width = geometry.tile.effector_width
        # Lattice extent: 2N − 1 region rows × 2M − 1 region columns.
        self.lattice_shape = (2 * self.rows - 1, 2 * self.cols - 1)
        x_west, y_north = geometry.tile_centre(0, 0)
        half = self.effector_width / 2
        self._x_west = x_west - half
        self._y_north = y_north + half
        self._width = (self.cols - 1) * self.pitch + self.effector_width
        self._height = (self.rows - 1) * self.pitch + self.effector_width
        self._regions: dict[RegionId, Region] = {}
        for i in range(self.lattice_shape[0]):
            for j in range(self.lattice_shape[1]):
                rid = RegionId(i, j)
                self._regions[rid] = self._make_region(rid)

    # -- the regions -------------------------------------------------------------------

    def _interval(self, k: int, start: float, sign: float) -> tuple[float, float]:
        """Lattice index k → (lo, hi) along one axis measured from ``start``."""
        base = (k // 2) * self.pitch
        lo, hi = (
            (base, base + self.effector_width)
            if k % 2 == 0
            else (
                base + self.effector_width,
                base + self.pitch,
            )
        )
        a, b = start + sign * lo, start + sign * hi
        return (min(a, b), max(a, b))

    def _make_region(self, rid: RegionId) -> Region:
        x0, x1 = self._interval(rid.j, self._x_west, +1.0)
        y0, y1 = self._interval(rid.i, self._y_north, -1.0)
        return Region(
            id=rid,
            kind=rid.kind,
            tiles=rid.tiles,
            bounds=(x0, x1, y0, y1),
            centre=((x0 + x1) / 2, (y0 + y1) / 2),
        )

    @property
    def outline(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the whole array surface, mm."""
        return (
            self._x_west,
            self._x_west + self._width,
            self._y_north - self._height,
            self._y_north,
        )

    def __iter__(self) -> Iterator[RegionId]:
        return iter(self._regions)

    def __len__(self) -> int:
        return len(self._regions)

    def __contains__(self, rid: object) -> bool:
        return rid in self._regions

    def region(self, rid: RegionId | str) -> Region:
        """The :class:`Region` for an id (or its text form); raises :class:`UnknownRegionError`."""
        key = RegionId.parse(rid) if isinstance(rid, str) else rid
        try:
            return self._regions[key]
        except KeyError:
            raise UnknownRegionError(
                key, f"a region of this {self.rows}×{self.cols} array"
            ) from None

    def regions(self, kind: RegionKind | None = None) -> list[Region]:
        """All regions (of one kind), lattice row-major."""
        return [r for r in self._regions.values() if kind is None or r.kind == kind]

    def tile_region(self, row: int, col: int) -> RegionId:
        return self.region(RegionId.tile(row, col)).id

    def neighbours(self, rid: RegionId) -> tuple[RegionId, ...]:
        """The regions sharing an edge with ``rid`` on this array."""
        self.region(rid)
        return tuple(n for n in rid.lattice_neighbours() if n in self._regions)

    def regions_touching(self, tiles: Iterable[TileIndex]) -> frozenset[RegionId]:
        """Every region one of ``tiles`` helps to act on (its TILE, strips and centres).

        A dead tile makes all of these unreliable: a strip needs both its tiles and
        a centre all four (see the pose table).
        """
        wanted = set(tiles)
        for r, c in wanted:
            if not (0 <= r < self.rows and 0 <= c < self.cols):
                raise UnknownRegionError(
                    f"tile ({r}, {c})", f"a tile in 0..{self.rows - 1} × 0..{self.cols - 1}"
                )
        return frozenset(rid for rid in self._regions if wanted.intersection(rid.tiles))

    # -- point lookup ------------------------------------------------------------------

    def lattice_at(self, points: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Lattice indices ``(i, j)`` of points, shape ``(..., 2)`` → ``(..., 2)``.

        ``points`` are ``(x, y)`` in mm, array frame; off-array (or NaN) points give
        ``(-1, -1)``.
        """
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"points must have shape (..., 2), got {p.shape}")
        u = p[..., 0] - self._x_west
        v = self._y_north - p[..., 1]
        ok = (u >= 0) & (u <= self._width) & (v >= 0) & (v <= self._height)
        j = self._axis_index(np.where(ok, u, 0.0), self.lattice_shape[1])
        i = self._axis_index(np.where(ok, v, 0.0), self.lattice_shape[0])
        out = np.stack([i, j], axis=-1)
        out[~ok] = -1
        return out

    def _axis_index(self, u: npt.NDArray[np.float64], n: int) -> npt.NDArray[np.int64]:
        q = np.floor(u / self.pitch)
        offset = u - q * self.pitch
        k = 2 * q.astype(np.int64) + (offset > self.effector_width)
        # u exactly on the far outer edge lands past the last tile: clamp it back.
        return np.minimum(k, n - 1)

    def region_at(self, x: float, y: float) -> RegionId | None:
        """The region containing (x, y) mm, array frame, or ``None`` when off the array."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        u = x - self._x_west
        v = self._y_north - y
        if not (0 <= u <= self._width and 0 <= v <= self._height):
            return None
        return RegionId(
            self._scalar_index(v, self.lattice_shape[0]),
            self._scalar_index(u, self.lattice_shape[1]),
        )

    def _scalar_index(self, u: float, n: int) -> int:
        q = math.floor(u / self.pitch)
        k = 2 * q + (1 if u - q * self.pitch > self.effector_width else 0)
        return min(k, n - 1)

    def regions_at(self, points: npt.ArrayLike) -> list[RegionId | None]:
        """:meth:`region_at` for a batch of points, shape ``(n, 2)``."""
        idx = self.lattice_at(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        return [None if i < 0 else RegionId(int(i), int(j)) for i, j in idx]
