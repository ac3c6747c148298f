"""What a several-object recording says about the run: tiles serving two objects at
once, object–object contacts, and how close the objects came.

Read from the record alone (the lines of :class:`~tilenet.coordinator.RunRecorder`,
as :func:`~tilenet.coordinator.read_run` returns them), so the same checks apply
to any run that was recorded:

* every ``serving`` record (one per change of an object's served or held tiles,
  carrying ``object``) updates that object's sets; a tile in two objects' served
  sets (or held sets) at the same moment is an overlap;
* ``object_contact`` records (the simulator's contact counter) are counted;
* ``object_positions`` records give the objects' true positions: the smallest
  plan-view distance between two centres, and the smallest *gap* — that
  distance less both objects' contact radii (the bounding circles of
  :mod:`sim.physics.objects`; negative means touching).

Units: mm, s (loop time of the records).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Overlap", "RunChecks", "check_record", "trajectories"]


@dataclass(frozen=True, slots=True)
class Overlap:
    """A tile in two objects' sets at loop time ``t``."""

    t: float
    tile: tuple[int, int]
    objects: tuple[int, int]
    what: str  # "served" or "held"


@dataclass(frozen=True)
class RunChecks:
    """The checks of one recording (see the module docstring)."""

    serving_changes: int
    overlaps: tuple[Overlap, ...]
    contacts: int
    position_samples: int
    min_gap_mm: float | None
    min_centre_mm: float | None
    min_pair: tuple[int, int] | None
    min_at_s: float | None
    contact_times: tuple[float, ...] = field(default=())

    @property
    def served_overlaps(self) -> int:
        return sum(o.what == "served" for o in self.overlaps)

    def to_dict(self) -> dict[str, Any]:
        return {
            "serving_changes": self.serving_changes,
            "served_overlaps": self.served_overlaps,
            "held_overlaps": sum(o.what == "held" for o in self.overlaps),
            "first_overlap": None
            if not self.overlaps
            else {
                "t": self.overlaps[0].t,
                "tile": list(self.overlaps[0].tile),
                "objects": list(self.overlaps[0].objects),
                "what": self.overlaps[0].what,
            },
            "contacts": self.contacts,
            "position_samples": self.position_samples,
            "min_gap_mm": self.min_gap_mm,
            "min_centre_mm": self.min_centre_mm,
            "min_pair": None if self.min_pair is None else list(self.min_pair),
            "min_at_s": self.min_at_s,
        }


def check_record(records: Iterable[Mapping[str, Any]], radii: Mapping[int, float]) -> RunChecks:
    """The checks of ``records`` (in file order); ``radii`` maps object id → contact
    radius (mm). Objects not in ``radii`` count with radius 0."""
    served: dict[int, set[tuple[int, int]]] = {}
    held: dict[int, set[tuple[int, int]]] = {}
    overlaps: list[Overlap] = []
    changes = contacts = samples = 0
    contact_times: list[float] = []
    best: tuple[float, float, tuple[int, int], float] | None = None
    for rec in records:
        kind = rec.get("kind")
        if kind == "serving":
            changes += 1
            obj = int(rec["object"])
            t = float(rec["t"])
            for what, table, tiles in (
                ("served", served, rec["tiles"]),
                ("held", held, rec["held"]),
            ):
                now = {(int(r), int(c)) for r, c in tiles}
                table[obj] = now
                for other, theirs in table.items():
                    if other != obj:
                        overlaps.extend(
                            Overlap(t, tile, (min(obj, other), max(obj, other)), what)
                            for tile in sorted(now & theirs)
                        )
        elif kind == "object_contact":
            contacts += 1
            contact_times.append(float(rec["t"]))
        elif kind == "object_positions":
            samples += 1
            best = _closest(rec, radii, best)
    gap, centre, pair, at = best if best is not None else (None, None, None, None)
    return RunChecks(
        serving_changes=changes,
        overlaps=tuple(overlaps),
        contacts=contacts,
        position_samples=samples,
        min_gap_mm=gap,
        min_centre_mm=centre,
        min_pair=pair,
        min_at_s=at,
        contact_times=tuple(contact_times),
    )


def _closest(
    rec: Mapping[str, Any],
    radii: Mapping[int, float],
    best: tuple[float, float, tuple[int, int], float] | None,
) -> tuple[float, float, tuple[int, int], float] | None:
    positions = {int(k): v for k, v in rec["positions"].items()}
    for a, b in itertools.combinations(sorted(positions), 2):
        pa, pb = positions[a], positions[b]
        d = math.hypot(pa[0] - pb[0], pa[1] - pb[1])
        gap = d - radii.get(a, 0.0) - radii.get(b, 0.0)
        if best is None or gap < best[0]:
            best = (gap, d, (a, b), float(rec["t"]))
    return best


def trajectories(
    records: Iterable[Mapping[str, Any]], *, every: int = 1
) -> dict[int, list[tuple[float, float, float]]]:
    """Every object's (t s, x mm, y mm) from the ``object_positions`` records,
    keeping one sample in ``every``."""
    out: dict[int, list[tuple[float, float, float]]] = {}
    k = 0
    for rec in records:
        if rec.get("kind") != "object_positions":
            continue
        if k % every == 0:
            t = float(rec["t"])
            for key, p in rec["positions"].items():
                out.setdefault(int(key), []).append((t, float(p[0]), float(p[1])))
        k += 1
    return out
