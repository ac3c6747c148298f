"""Triangle meshes of the surface: what a viewer draws, and heights read off them.

:class:`SheetMesh` is what :meth:`sim.physics.SurfacePhysics.sheet_mesh`
returns: the plates and the material as one triangle soup at the current
simulated time, array frame, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["SheetMesh", "grid_faces", "top_of_triangles"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True)
class SheetMesh:
    """The surface as triangles at simulated ``time`` (s).

    ``vertices`` (N, 3) float, array frame, mm; ``faces`` (F, 3) vertex
    indices, counter-clockwise seen from above when the surface is not
    folded over; ``kind`` (F,) the :class:`~sim.physics.PieceKind` value of the
    region each face belongs to (plate, strip, centre); ``pvc`` (F,) whether
    the face is PVC-bonded material (True) or bare rubber (False), by the
    sheet's region layout (:mod:`sim.physics.sheet_params`; the 2.5D and
    MuJoCo models label faces by the default layout but do not simulate the
    difference). Vertices on shared boundaries may be repeated.
    """

    time: float
    vertices: FloatArray
    faces: IntArray
    kind: npt.NDArray[np.int8]
    pvc: npt.NDArray[np.bool_]

    def __post_init__(self) -> None:
        n = len(self.faces)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"vertices must be (N, 3), got {self.vertices.shape}")
        if self.faces.shape != (n, 3) or self.kind.shape != (n,) or self.pvc.shape != (n,):
            raise ValueError(
                f"faces (F, 3), kind (F,) and pvc (F,) must agree, got {self.faces.shape}, "
                f"{self.kind.shape} and {self.pvc.shape}"
            )


def grid_faces(rows: int, cols: int, offset: int = 0) -> IntArray:
    """Triangles of a (rows × cols)-vertex grid numbered row-major from
    ``offset`` (row index along t, column along s): (2·(rows−1)·(cols−1), 3),
    counter-clockwise when s runs east and t north."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel() + offset
    b, d = a + 1, a + cols
    e = d + 1
    out: IntArray = np.concatenate(
        [np.stack([a, b, e], -1), np.stack([a, e, d], -1)], axis=0
    ).astype(np.intp)
    return out


def top_of_triangles(tri: FloatArray, p: FloatArray) -> FloatArray:
    """Highest z (mm) of triangles ``tri`` (T, 3, 3) over plan points ``p`` (N, 2); NaN if none."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0 = (b - a)[None, :, :2]
    v1 = (c - a)[None, :, :2]
    v2 = p[:, None, :] - a[None, :, :2]
    den = v0[..., 0] * v1[..., 1] - v1[..., 0] * v0[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (v2[..., 0] * v1[..., 1] - v1[..., 0] * v2[..., 1]) / den
        l2 = (v0[..., 0] * v2[..., 1] - v2[..., 0] * v0[..., 1]) / den
    l0 = 1.0 - l1 - l2
    eps = 1e-9
    inside = (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps) & (np.abs(den) > 1e-12)
    z = l0 * a[None, :, 2] + l1 * b[None, :, 2] + l2 * c[None, :, 2]
    z = np.where(inside, z, -np.inf)
    top = z.max(axis=1)
    out: FloatArray = np.where(np.isfinite(top), top, np.nan)
    return out
