"""Locating plan points on the deformable sheet: which cell lies over (x, y), where in it, how high.

The sheet's nodes move, so a plan point's material coordinates are found
each time: the inverse bilinear map of each candidate cell's plan-view
quad (:mod:`sim.physics.bilinear`), among the cells near a hint first (the
object's last cell), then among all; where the sheet folds over itself the
highest cell wins. The compiled path (:func:`sim.physics.sheet_kernels.locate_near`)
does the near search with the same arithmetic.

Units: mm; cells by flat (j, i) index over the grid's (nv − 1) × (nu − 1) cells.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim.physics import sheet_kernels
from sim.physics.bilinear import EDGE_TOL, inverse_bilinear
from sim.physics.sheet_grid import SheetGrid
from sim.physics.sheet_solver import SheetState

__all__ = ["REACH", "SheetLocator"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
#: Cells searched around a hint cell, each way.
REACH = 3


class SheetLocator:
    """Plan points on ``state``'s sheet (the grid ``grid``); ``compiled``: the
    near search in the numba kernel."""

    def __init__(self, grid: SheetGrid, state: SheetState, compiled: bool) -> None:
        self.grid = grid
        self.state = state
        self.compiled = compiled

    def cell_quads(self, cells: IntArray) -> FloatArray:
        """Plan-view corners q00, q10, q01, q11 of cells (flat (j, i) index), (n, 4, 2)."""
        g = self.grid
        j, i = np.divmod(cells, g.nu - 1)
        base = j * g.nu + i
        idx = np.stack([base, base + 1, base + g.nu, base + g.nu + 1], -1)
        out: FloatArray = self.state.x[idx, :2]
        return out

    def locate_cells(
        self, cells: IntArray, pts: FloatArray
    ) -> tuple[IntArray, FloatArray, FloatArray]:
        """The cell among ``cells`` containing each of ``pts`` (the highest where
        several do), with (s, t); cell −1 where none does."""
        quads = self.cell_quads(cells)
        s, t = inverse_bilinear(quads[None], pts[:, None, :])
        lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
        inside = (s >= lo) & (s <= hi) & (t >= lo) & (t <= hi)
        z = np.full(inside.shape, -np.inf)
        if inside.any():
            r, c = np.nonzero(inside)
            z[r, c] = self.material_points(cells[c], s[r, c], t[r, c])[:, 2]
        best = np.argmax(z, axis=1)
        rows = np.arange(len(pts))
        found = inside[rows, best]
        cell = np.where(found, cells[best], -1)
        return (
            cell,
            np.clip(np.where(found, s[rows, best], 0.0), 0.0, 1.0),
            np.clip(np.where(found, t[rows, best], 0.0), 0.0, 1.0),
        )

    def locate_all(self, pts: FloatArray) -> tuple[IntArray, FloatArray, FloatArray]:
        g = self.grid
        return self.locate_cells(np.arange((g.nv - 1) * (g.nu - 1)), pts)

    def locate_near(
        self, hint: int, pts: FloatArray
    ) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """Locate ``pts`` among the cells near cell ``hint`` (−1: none), then
        anywhere: (cell, s, t, sheet height z (NaN off the sheet))."""
        g = self.grid
        if hint >= 0 and self.compiled:
            j0, i0 = divmod(hint, g.nu - 1)
            cell, stz = sheet_kernels.locate_near(self.state.x, g.nv, g.nu, j0, i0, REACH, pts)
            s, t, z = stz[:, 0].copy(), stz[:, 1].copy(), stz[:, 2].copy()
        elif hint >= 0:
            j0, i0 = divmod(hint, g.nu - 1)
            jj = np.arange(max(j0 - REACH, 0), min(j0 + REACH + 1, g.nv - 1))
            ii = np.arange(max(i0 - REACH, 0), min(i0 + REACH + 1, g.nu - 1))
            near = (jj[:, None] * (g.nu - 1) + ii[None, :]).ravel()
            cell, s, t = self.locate_cells(near, pts)
            z = np.full(len(pts), np.nan)
        else:
            cell, s, t = self.locate_all(pts)
            z = np.full(len(pts), np.nan)
        missing = cell < 0
        if missing.any():
            c2, s2, t2 = self.locate_all(pts[missing])
            cell[missing], s[missing], t[missing] = c2, s2, t2
        todo = (cell >= 0) & (missing | np.isnan(z))
        if todo.any():
            z[todo] = self.material_points(cell[todo], s[todo], t[todo])[:, 2]
        z[cell < 0] = np.nan
        return cell, s, t, z

    def node_weights(
        self, cells: IntArray, s: FloatArray, t: FloatArray
    ) -> tuple[IntArray, FloatArray]:
        """Flat node indices (4n,) and bilinear weights (4n,) of located points."""
        g = self.grid
        j, i = np.divmod(cells, g.nu - 1)
        base = j * g.nu + i
        nodes = np.concatenate([base, base + 1, base + g.nu, base + g.nu + 1])
        w = np.concatenate([(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t])
        return nodes, w

    def point(self, cell: int, s: float, t: float) -> FloatArray:
        """One sheet point (3,) mm at located (cell, s, t)."""
        nu = self.grid.nu
        j, i = divmod(cell, nu - 1)
        a = j * nu + i
        x = self.state.x
        out: FloatArray = (1 - t) * ((1 - s) * x[a] + s * x[a + 1]) + t * (
            (1 - s) * x[a + nu] + s * x[a + nu + 1]
        )
        return out

    def material_points(self, cells: IntArray, s: FloatArray, t: FloatArray) -> FloatArray:
        """Sheet points (n, 3) mm at located (cell, s, t)."""
        nodes, w = self.node_weights(cells, s, t)
        n = len(cells)
        p = self.state.x[nodes] * w[:, None]
        out: FloatArray = p[:n] + p[n : 2 * n] + p[2 * n : 3 * n] + p[3 * n :]
        return out
