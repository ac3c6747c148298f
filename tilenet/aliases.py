"""Type aliases and constants the whole of tilenet shares (declared once, here).

* :data:`TileIndex` — a tile's grid position ``(row, col)``: row 0 is the north
  edge, col 0 the west edge (``docs/conventions.md``).
* :data:`Pose` — a plate pose ``(δ rad, φ rad, r mm)`` in the **array** frame
  unless a name says ``tile``: δ the azimuth of the effector centre O_E from
  array +x, counter-clockwise; φ its polar angle from the tile's z axis; r the
  distance O_B → O_E.
* :data:`NEUTRAL_POSE` — the rest pose every tile starts from and returns to
  (docs/protocol.md §6: flat, 90 mm up; the same in every frame since φ = 0).
"""

from __future__ import annotations

from firmware_proto.messages.common import NEUTRAL_POSE

__all__ = ["NEUTRAL_POSE", "Pose", "TileIndex"]

#: Grid position (row, col) of a tile.
TileIndex = tuple[int, int]

#: A plate pose (δ rad, φ rad, r mm); array frame unless named otherwise.
Pose = tuple[float, float, float]
