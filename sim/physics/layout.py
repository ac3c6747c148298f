"""Which surface pieces an array has, how they are numbered and which can overlap a point.

Pieces are numbered plates first (row-major), then east–west strips (between
(r, c) and (r, c+1)), then north–south strips (between (r, c) and (r+1, c)),
then centre squares (between (r, c) and (r+1, c+1)). Each piece is a plan-view
quadrilateral q00, q10, q01, q11 whose corners are plate corners (see
:mod:`sim.physics.surface`); the tables here depend on the array's shape only
and are built once per shape (:func:`layout`).
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum

import numpy as np
import numpy.typing as npt

__all__ = ["BLOCK_REACH", "Layout", "PieceKind", "layout"]

IntArray = npt.NDArray[np.intp]

#: Half-width, in grid cells, of the block a point query prepares at once.
BLOCK_REACH = 2

# Corner indices in tilenet.kinematics.CORNER_NAMES order.
_NE, _NW, _SW, _SE = 0, 1, 2, 3


class PieceKind(IntEnum):
    """What a surface piece is made of."""

    PLATE = 0
    STRIP = 1
    CENTRE = 2


_STRIP = int(PieceKind.STRIP)

PieceIndex = Callable[[int, int], int]


class Layout:
    """Piece indices and candidate tables of a ``rows`` × ``cols`` array.

    ``plate(r, c)``, ``ew(r, c)``, ``ns(r, c)``, ``centre(r, c)``: piece index,
    −1 outside the array. ``candidates`` (cell_rows, cell_cols, 9): the pieces
    that can overlap each nominal grid cell (between four tile centres), −1
    padded. ``quad_source`` (n_piece, 4): per piece, the flat (tile·4 + corner)
    index of q00, q10, q01, q11. ``centre_strips`` (n_centre, 4): the strips
    bounding each centre square, south, north, west, east.
    """

    def __init__(self, rows: int, cols: int) -> None:
        self.rows, self.cols = rows, cols
        n_plate = rows * cols
        n_ew = rows * (cols - 1)
        n_ns = (rows - 1) * cols
        n_centre = (rows - 1) * (cols - 1)
        self.n_plate, self.n_strip, self.n_centre = n_plate, n_ew + n_ns, n_centre
        self.strip0 = n_plate
        self.centre0 = n_plate + n_ew + n_ns
        self.n_piece = self.centre0 + n_centre
        kind = np.empty(self.n_piece, dtype=np.intp)
        kind[:n_plate] = PieceKind.PLATE
        kind[n_plate : self.centre0] = PieceKind.STRIP
        kind[self.centre0 :] = PieceKind.CENTRE
        self.kind = kind
        self.kind_list = [int(k) for k in kind]
        self.plate, self.ew, self.ns, self.centre = _index_functions(rows, cols, self.strip0, n_ew)
        self.candidates = self._candidate_table()
        cell_rows, cell_cols = self.candidates.shape[:2]
        self.candidate_lists = [
            [[int(i) for i in self.candidates[r, c] if i >= 0] for c in range(cell_cols)]
            for r in range(cell_rows)
        ]
        self.quad_source = self._quad_sources()
        piece_cell: dict[int, tuple[int, int]] = {}
        for r in range(cell_rows):
            for c in range(cell_cols):
                for i in self.candidates[r, c]:
                    piece_cell.setdefault(int(i), (r, c))
        self.piece_cell = piece_cell
        self._blocks: dict[tuple[int, int], tuple[IntArray, IntArray]] = {}
        ew, ns = self.ew, self.ns
        self.centre_strips = np.array(
            [
                [ew(r + 1, c), ew(r, c), ns(r, c), ns(r, c + 1)]
                for r in range(rows - 1)
                for c in range(cols - 1)
            ],
            dtype=np.intp,
        ).reshape(n_centre, 4)
        self.centre_strip_lists = [
            [int(i) - self.strip0 for i in row] for row in self.centre_strips
        ]

    def _candidate_table(self) -> IntArray:
        plate, ew, ns, centre = self.plate, self.ew, self.ns, self.centre
        cell_rows, cell_cols = max(self.rows - 1, 1), max(self.cols - 1, 1)
        cand = np.full((cell_rows, cell_cols, 9), -1, dtype=np.intp)
        for r in range(cell_rows):
            for c in range(cell_cols):
                cand[r, c] = [
                    plate(r, c),
                    plate(r, c + 1),
                    plate(r + 1, c),
                    plate(r + 1, c + 1),
                    ew(r, c),
                    ew(r + 1, c),
                    ns(r, c),
                    ns(r, c + 1),
                    centre(r, c),
                ]
        return cand

    def _quad_sources(self) -> IntArray:
        rows, cols = self.rows, self.cols
        src = np.zeros((self.n_piece, 4), dtype=np.intp)

        def at(r: int, c: int, corner: int) -> int:
            return (r * cols + c) * 4 + corner

        for r in range(rows):
            for c in range(cols):
                src[self.plate(r, c)] = [at(r, c, k) for k in (_SW, _SE, _NW, _NE)]
                if c + 1 < cols:
                    src[self.ew(r, c)] = [
                        at(r, c, _SE),
                        at(r, c, _NE),
                        at(r, c + 1, _SW),
                        at(r, c + 1, _NW),
                    ]
                if r + 1 < rows:
                    src[self.ns(r, c)] = [
                        at(r + 1, c, _NW),
                        at(r + 1, c, _NE),
                        at(r, c, _SW),
                        at(r, c, _SE),
                    ]
                if r + 1 < rows and c + 1 < cols:
                    src[self.centre(r, c)] = [
                        at(r + 1, c, _NE),
                        at(r + 1, c + 1, _NW),
                        at(r, c, _SE),
                        at(r, c + 1, _SW),
                    ]
        return src

    def block(self, r0: int, c0: int) -> tuple[IntArray, IntArray]:
        """(tiles, strips) of the cells within ±BLOCK_REACH of candidate cell (r0, c0).

        A point query prepares this whole block in one batch, so an object and
        its footprint stencil moving across neighbouring cells cost one
        kinematics call and one catenary solve per pose update."""
        key = (r0, c0)
        if key not in self._blocks:
            cand, src = self.candidates, self.quad_source
            cell_rows, cell_cols = cand.shape[:2]
            reach = BLOCK_REACH
            pieces = {
                int(i)
                for rr in range(max(r0 - reach, 0), min(r0 + reach + 1, cell_rows))
                for cc in range(max(c0 - reach, 0), min(c0 + reach + 1, cell_cols))
                for i in cand[rr, cc]
                if i >= 0
            }
            tiles = sorted({int(j) // 4 for i in pieces for j in src[i]})
            strips = sorted(i - self.strip0 for i in pieces if self.kind_list[i] == _STRIP)
            self._blocks[key] = (np.array(tiles, dtype=np.intp), np.array(strips, dtype=np.intp))
        return self._blocks[key]


def _index_functions(
    rows: int, cols: int, strip0: int, n_ew: int
) -> tuple[PieceIndex, PieceIndex, PieceIndex, PieceIndex]:
    """plate, ew, ns and centre index functions of (r, c), −1 outside the array."""
    centre0 = strip0 + n_ew + (rows - 1) * cols

    def plate(r: int, c: int) -> int:
        return r * cols + c if 0 <= r < rows and 0 <= c < cols else -1

    def ew(r: int, c: int) -> int:  # strip between (r, c) and (r, c+1)
        return strip0 + r * (cols - 1) + c if 0 <= r < rows and 0 <= c < cols - 1 else -1

    def ns(r: int, c: int) -> int:  # strip between (r, c) and (r+1, c)
        ok = 0 <= r < rows - 1 and 0 <= c < cols
        return strip0 + n_ew + r * cols + c if ok else -1

    def centre(r: int, c: int) -> int:
        ok = 0 <= r < rows - 1 and 0 <= c < cols - 1
        return centre0 + r * (cols - 1) + c if ok else -1

    return plate, ew, ns, centre


_LAYOUTS: dict[tuple[int, int], Layout] = {}


def layout(rows: int, cols: int) -> Layout:
    """The (cached) :class:`Layout` of a ``rows`` × ``cols`` array."""
    key = (rows, cols)
    if key not in _LAYOUTS:
        _LAYOUTS[key] = Layout(rows, cols)
    return _LAYOUTS[key]
