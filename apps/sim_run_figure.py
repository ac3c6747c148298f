"""Trajectory figures in the style of the paper's manipulation plots.

Plan view of the array (x east, y north, mm, array frame): the outline, every
region shaded by kind (tile end-effectors darker, inter-tile strips lighter,
centre squares lightest), then one or more object trajectories, each with its
start (circle) and its targets (crosses, numbered when there are several, as
the paper marks intermediate targets of a cycle). A legend below the plot says
what the shading and the markers mean.

Needs matplotlib (the ``[plot]`` extra); :class:`FigureUnavailable` says so
when it is missing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tilenet.regions import RegionKind, RegionPartition

__all__ = ["FigureUnavailable", "Track", "plot_trajectories"]

_FILL = {RegionKind.TILE: "#c9c9c9", RegionKind.INTER_TILE: "#e6e6e6", RegionKind.CENTRE: "#f3f3f3"}
_REGION_LABEL = {
    RegionKind.TILE: "tile (end-effector)",
    RegionKind.INTER_TILE: "inter-tile strip",
    RegionKind.CENTRE: "centre square",
}


def _draw_regions(ax: Any, partition: RegionPartition, rectangle: Any) -> None:
    """Every region shaded by kind, and the array outline."""
    for rid in partition:
        reg = partition.region(rid)
        bx0, bx1, by0, by1 = reg.bounds
        ax.add_patch(
            rectangle(
                (bx0, by0),
                bx1 - bx0,
                by1 - by0,
                facecolor=_FILL[reg.kind],
                edgecolor="#9a9a9a",
                linewidth=0.5,
                zorder=0,
            )
        )
    x0, x1, y0, y1 = partition.outline
    ax.add_patch(
        rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="black", linewidth=1.2)
    )


def _legend(ax: Any, plt: Any, *, has_path: bool, failed: bool) -> None:
    """What the markers and the shading mean, below the plot (it never hides the path)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Patch(facecolor=_FILL[kind], edgecolor="#9a9a9a", linewidth=0.5, label=_REGION_LABEL[kind])
        for kind in (RegionKind.TILE, RegionKind.INTER_TILE, RegionKind.CENTRE)
    ]
    handles.append(
        Line2D(
            [],
            [],
            marker="o",
            color="tab:blue",
            markeredgecolor="black",
            linestyle="",
            markersize=5,
            label="start",
        )
    )
    handles.append(
        Line2D(
            [],
            [],
            marker="x",
            color="tab:red",
            markeredgewidth=2,
            linestyle="",
            markersize=8,
            label="target",
        )
    )
    if has_path:
        handles.append(Line2D([], [], color="tab:blue", linewidth=1.2, label="object path"))
    if failed:
        handles.append(
            Line2D([], [], color="tab:blue", linewidth=1.2, linestyle="--", label="not reached")
        )
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=3,
        fontsize=7,
        frameon=False,
    )


class FigureUnavailable(RuntimeError):
    """matplotlib is not installed (``pip install 'tilenet[plot]'``)."""


@dataclass(frozen=True)
class Track:
    """One trajectory to draw: ``xy`` (N, 2) mm, ``start`` and ``targets`` (x, y) mm,
    and whether the run ``reached`` its last target (drawn solid, else dashed)."""

    xy: npt.NDArray[np.float64]
    start: tuple[float, float]
    targets: Sequence[tuple[float, float]]
    reached: bool = True


def plot_trajectories(
    partition: RegionPartition,
    tracks: Sequence[Track],
    path: str | Path,
    *,
    title: str = "",
    number_targets: bool | None = None,
) -> Path:
    """Draw ``tracks`` over ``partition`` and save a PNG at ``path``; returns the path."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Rectangle
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise FigureUnavailable(
            "matplotlib is needed for figures: pip install 'tilenet[plot]'"
        ) from exc
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    x0, x1, y0, y1 = partition.outline
    fig, ax = plt.subplots(figsize=(5.2, 5.2 * (y1 - y0) / (x1 - x0) + 1.2), dpi=150)
    _draw_regions(ax, partition, Rectangle)
    colours = plt.get_cmap("viridis" if len(tracks) > 1 else "tab10")
    numbered = (
        number_targets if number_targets is not None else any(len(t.targets) > 1 for t in tracks)
    )
    drawn_targets: set[tuple[float, float]] = set()
    for k, tr in enumerate(tracks):
        colour = colours(k / max(1, len(tracks) - 1)) if len(tracks) > 1 else "tab:blue"
        xy = np.asarray(tr.xy, dtype=np.float64).reshape(-1, 2)
        if len(xy):
            ax.plot(
                xy[:, 0],
                xy[:, 1],
                color=colour,
                linewidth=1.2,
                linestyle="-" if tr.reached else "--",
                zorder=3,
            )
        ax.plot(*tr.start, "o", color=colour, markersize=5, markeredgecolor="black", zorder=4)
        for i, tgt in enumerate(tr.targets):
            key = (round(tgt[0], 1), round(tgt[1], 1))
            if key in drawn_targets:
                continue
            drawn_targets.add(key)
            ax.plot(*tgt, "x", color="tab:red", markersize=9, markeredgewidth=2, zorder=5)
            if numbered:
                ax.annotate(str(i + 1), tgt, textcoords="offset points", xytext=(6, 6), fontsize=8)
    _legend(
        ax, plt, has_path=any(len(t.xy) for t in tracks), failed=any(not t.reached for t in tracks)
    )
    pad = 15.0
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
