"""The trajectory figure says what its markers and shading mean (a legend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from apps.sim_run_figure import Track, plot_trajectories
from tilenet.geometry import ArrayGeometry
from tilenet.regions import RegionPartition


def test_the_legend_names_regions_start_target_and_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib.axes

    labels: list[str] = []
    real = matplotlib.axes.Axes.legend

    def spy(self: Any, *args: Any, **kwargs: Any) -> Any:
        labels.extend(h.get_label() for h in kwargs.get("handles", []))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "legend", spy)
    part = RegionPartition(ArrayGeometry(rows=2, cols=2))
    xy = np.array([[-130.5, 130.5], [0.0, 130.5], [100.0, 130.5]])
    track = Track(xy, (-130.5, 130.5), [(130.5, 130.5)], reached=False)
    out = plot_trajectories(part, [track], tmp_path / "t.png", title="test")
    assert out.stat().st_size > 10_000
    assert labels == [
        "tile (end-effector)",
        "inter-tile strip",
        "centre square",
        "start",
        "target",
        "object path",
        "not reached",
    ]
