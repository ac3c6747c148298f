"""Animations of a run for papers and READMEs: the scene's entity values as frames.

:class:`AnimationBackend` is a :class:`~tilenet.viewer.entities.ViewBackend`
that keeps the newest value of every entity and, every ``speed / fps`` seconds
of run time, takes a snapshot; :meth:`AnimationBackend.close` draws each
snapshot with matplotlib (Agg) — a 3D view of the region map, the plates, the
sheet, the objects, routes, trails and targets, beside the distance to target
so far — and writes a GIF (Pillow) or, for ``.mp4``, a video (ffmpeg, where
installed). The same scene that drives the live viewer drives the frames, so
an animation shows what the viewer showed.

Needs matplotlib and Pillow (the ``plot`` extra); :class:`AnimationError`
names what is missing or wrong (an unknown suffix, no ffmpeg for ``.mp4``).
"""

from __future__ import annotations

import importlib
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tilenet.viewer import entities as ent
from tilenet.viewer.entities import (
    Boxes,
    Cylinders,
    Ellipsoids,
    EntityValue,
    Lines,
    Mesh,
    Points,
    Scalars,
    Text,
)

__all__ = ["AnimationBackend", "AnimationError", "FrameBackend", "render_frame"]

FloatArray = npt.NDArray[np.float64]
SUFFIXES = (".gif", ".mp4")


class AnimationError(RuntimeError):
    """An animation that cannot be written: what was expected and what is missing."""


def check_animation_path(path: str | Path) -> Path:
    """``path`` if it names a GIF or (with ffmpeg) an MP4 in a writable folder;
    :class:`AnimationError` otherwise — for checking an option before a run."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise AnimationError(f"--animate must end in .gif or .mp4, got {str(path)!r}")
    if p.suffix.lower() == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise AnimationError("an .mp4 needs ffmpeg (apt-get install ffmpeg); write a .gif")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise AnimationError(f"cannot write {p}: {parent} is not a folder")
    return p


def _rgba(colours: npt.ArrayLike | None, n: int, default: str = "#607d8b") -> Any:
    if colours is None:
        return [default] * n
    return np.asarray(colours, dtype=np.float64).reshape(-1, 4)[:n] / 255.0


def _rotations(q: FloatArray) -> FloatArray:
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _box_tops(b: Boxes) -> FloatArray:
    """Top faces (N, 4, 3) of boxes, mm."""
    signs = np.array([[1, 1, 1], [-1, 1, 1], [-1, -1, 1], [1, -1, 1]], dtype=np.float64)
    local = signs[None, :, :] * b.half_sizes[:, None, :]
    if b.quaternions is None:
        return local + b.centres[:, None, :]
    rot = _rotations(np.asarray(b.quaternions, dtype=np.float64))
    out: FloatArray = np.einsum("nij,nkj->nki", rot, local) + b.centres[:, None, :]
    return out


@dataclass(frozen=True)
class _Frame:
    t: float
    values: dict[str, EntityValue]
    last_log: str


class _SceneState:
    """What a drawn backend keeps of the logged scene: the newest value of every
    entity (static ones apart), the scalar series, the last log line, and the run
    time ``_t`` (s) of the last :meth:`set_time`."""

    def __init__(self, path: Path, size: tuple[float, float], dpi: int, title: str) -> None:
        self.path, self.size, self.dpi, self.title = path, size, dpi, title
        self.frames: list[_Frame] = []
        self.series: dict[str, list[tuple[float, tuple[float, ...]]]] = defaultdict(list)
        self._latest: dict[str, EntityValue] = {}
        self._static: dict[str, EntityValue] = {}
        self._t = 0.0
        self._last_log = ""
        self.written: Path | None = None

    def _snapshot(self, t: float) -> _Frame:
        """The scene as it stands, stamped with run time ``t`` (s)."""
        return _Frame(t, {**self._static, **self._latest}, self._last_log)

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None:
        if isinstance(value, Scalars):
            self.series[path].append((self._t, value.values))
        elif isinstance(value, Text):
            self._last_log = value.text
        elif static:
            self._static[path] = value
        else:
            self._latest[path] = value

    def flush(self) -> None:
        pass


class AnimationBackend(_SceneState):
    """Snapshots of the scene every ``speed / fps`` s of run time, drawn into ``path``.

    ``fps`` frames per second of the animation; ``speed`` run seconds per
    animation second; ``size`` (width, height) inches at ``dpi``.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float = 8.0,
        speed: float = 2.0,
        size: tuple[float, float] = (8.0, 4.5),
        dpi: int = 80,
        title: str = "",
    ) -> None:
        if not (math.isfinite(fps) and fps > 0 and math.isfinite(speed) and speed > 0):
            raise AnimationError(f"fps and speed must be > 0, got fps={fps}, speed={speed}")
        super().__init__(check_animation_path(path), size, dpi, title)
        self.fps, self.speed = fps, speed
        self._next = 0.0

    def set_time(self, t: float) -> None:
        period = self.speed / self.fps
        while self._next <= t:
            self.frames.append(self._snapshot(self._next))
            self._next += period
        self._t = t

    def close(self) -> None:
        """Draw every frame and write the file (once; nothing if there are no frames)."""
        if self.written is not None or not self.frames:
            return
        self.frames.append(self._snapshot(self._t))
        self.written = _write(self)


class FrameBackend(_SceneState):
    """One still (a PNG at ``path``) of the scene at run time ``at_s`` (s from the
    run's first record; None: at the end), drawn like an animation's frame."""

    def __init__(
        self,
        path: str | Path,
        *,
        at_s: float | None = None,
        size: tuple[float, float] = (8.0, 4.5),
        dpi: int = 100,
        title: str = "",
    ) -> None:
        p = Path(path)
        if p.suffix.lower() != ".png":
            raise AnimationError(f"--frame must end in .png, got {str(path)!r}")
        if at_s is not None and not (math.isfinite(at_s) and at_s >= 0):
            raise AnimationError(f"--frame-at must be >= 0 s, got {at_s}")
        super().__init__(p, size, dpi, title)
        self.at_s = at_s

    def set_time(self, t: float) -> None:
        if self.at_s is not None and t > self.at_s and not self.frames:
            self.frames.append(self._snapshot(self._t))
        self._t = t

    def close(self) -> None:
        """Draw the still and write it (once)."""
        if self.written is not None:
            return
        frame = self.frames[0] if self.frames else self._snapshot(self._t)
        fig = _figure(self)
        render_frame(fig, frame.values, self.series, frame.t, title=self.title, log=frame.last_log)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(self.path, dpi=self.dpi)
        import matplotlib.pyplot as plt

        plt.close(fig)
        self.written = self.path


def _figure(anim: _SceneState) -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise AnimationError("animations need matplotlib: pip install 'tilenet[plot]'") from exc
    return plt.figure(figsize=anim.size, dpi=anim.dpi)


def _write(anim: AnimationBackend) -> Path:
    fig = _figure(anim)
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if anim.path.suffix.lower() == ".gif":
        writer: Any = animation.PillowWriter(fps=round(anim.fps))
    else:
        writer = animation.FFMpegWriter(fps=round(anim.fps), bitrate=1800)
    anim.path.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(anim.path), anim.dpi):
        for frame in anim.frames:
            fig.clf()
            render_frame(
                fig, frame.values, anim.series, frame.t, title=anim.title, log=frame.last_log
            )
            writer.grab_frame()
    plt.close(fig)
    return anim.path


def render_frame(
    fig: Any,
    values: dict[str, EntityValue],
    series: dict[str, list[tuple[float, tuple[float, ...]]]],
    t: float,
    *,
    title: str = "",
    log: str = "",
) -> None:
    """Draw one frame on matplotlib figure ``fig``: the 3D scene at time ``t`` (s)
    from ``values`` (entity path → newest value) and the distance-to-target
    series up to ``t``."""
    # Drawn in a fixed order (map, sheet, plates, objects, lines) rather than by
    # mplot3d's per-collection depth sort, which puts the map over the plates.
    ax = fig.add_axes((0.0, 0.0, 0.62, 0.92), projection="3d", computed_zorder=False)
    _draw_scene(ax, values)
    ax.set_title(f"{title}  t = {t:5.1f} s".strip(), fontsize=9)
    plot = fig.add_axes((0.70, 0.18, 0.28, 0.62))
    for path, samples in sorted(series.items()):
        if not path.startswith("timeline/distance/"):
            continue
        pts = [(st, v[0]) for st, v in samples if st <= t + 1e-9]
        if pts:
            ts, ds = zip(*pts, strict=True)
            plot.plot(ts, ds, label=f"object {path.rsplit('/', 1)[-1]}", linewidth=1.2)
    plot.set_xlabel("t (s)", fontsize=8)
    plot.set_ylabel("distance to target (mm)", fontsize=8)
    plot.tick_params(labelsize=7)
    plot.set_ylim(bottom=0)
    if log:
        fig.text(0.01, 0.01, log[:110], fontsize=6, color="#555555")


def _draw_scene(ax: Any, values: dict[str, EntityValue]) -> None:
    Poly3DCollection = _poly3d()

    regions = values.get(ent.REGIONS)
    if isinstance(regions, Boxes):
        tops = _box_tops(regions)
        tops[..., 2] = 0.0
        ax.add_collection3d(
            Poly3DCollection(
                tops,
                facecolors=_rgba(regions.colours, len(tops)),
                edgecolors="#9a9a9a",
                linewidths=0.2,
                zorder=0,
            )
        )
    sheet = values.get(ent.SHEET)
    if isinstance(sheet, Mesh):
        tri = sheet.vertices[sheet.faces]
        cols = _rgba(
            None if sheet.vertex_colours is None else sheet.vertex_colours[sheet.faces[:, 0]],
            len(tri),
            "#e0b98c",
        )
        ax.add_collection3d(
            Poly3DCollection(tri, facecolors=cols, edgecolors="none", alpha=0.85, zorder=1)
        )
    plates = values.get(ent.PLATES)
    if isinstance(plates, Boxes):
        ax.add_collection3d(
            Poly3DCollection(
                _box_tops(plates),
                facecolors=_rgba(plates.colours, len(plates.centres)),
                edgecolors="#263238",
                linewidths=0.4,
                zorder=2,
            )
        )
    for path, v in sorted(values.items()):
        if path.startswith(("world/route/", "world/trail/")) and isinstance(v, Lines):
            for k, strip in enumerate(v.strips):
                col = _rgba(v.colours, k + 1)[-1] if v.colours is not None else "black"
                style = "-" if path.startswith("world/trail/") else "--"
                ax.plot(
                    strip[:, 0],
                    strip[:, 1],
                    strip[:, 2],
                    style,
                    color=col,
                    linewidth=1.5 if style == "-" else 1.0,
                    zorder=5,
                )
        elif path.startswith("world/targets/") and isinstance(v, Points):
            ax.scatter(
                v.positions[:, 0],
                v.positions[:, 1],
                v.positions[:, 2],
                marker="x",
                s=60,
                c="#e53935",
                depthshade=False,
                zorder=6,
            )
        elif path.startswith("world/objects/") and isinstance(
            v, Boxes | Ellipsoids | Cylinders | Mesh
        ):
            _draw_object(ax, v)
        elif (
            path.startswith("world/tracked/")
            and isinstance(v, Points)
            and not any(p.startswith("world/objects/") for p in values)
        ):
            ax.scatter(
                v.positions[:, 0],
                v.positions[:, 1],
                v.positions[:, 2],
                s=40,
                c=_rgba(v.colours, 1),
                depthshade=False,
                zorder=4,
            )
    outline = values.get(ent.ARRAY)
    if isinstance(outline, Lines) and outline.strips:
        s = outline.strips[0]
        pad = 40.0
        ax.set_xlim(s[:, 0].min() - pad, s[:, 0].max() + pad)
        ax.set_ylim(s[:, 1].min() - pad, s[:, 1].max() + pad)
        span = s[:, 0].max() - s[:, 0].min()
        ax.set_zlim(0, max(200.0, 0.45 * span))
    ax.set_box_aspect((1, 1, 0.35))
    ax.view_init(elev=32, azim=-62)
    ax.set_axis_off()


def _poly3d() -> Any:
    # Any: mpl_toolkits ships no type information.
    return importlib.import_module("mpl_toolkits.mplot3d.art3d").Poly3DCollection


def _draw_object(ax: Any, v: Boxes | Ellipsoids | Cylinders | Mesh) -> None:
    Poly3DCollection = _poly3d()

    if isinstance(v, Mesh):
        ax.add_collection3d(
            Poly3DCollection(
                v.vertices[v.faces],
                facecolors=_rgba(v.vertex_colours, len(v.faces)),
                edgecolors="black",
                linewidths=0.3,
                zorder=3,
            )
        )
        return
    if isinstance(v, Boxes):
        c, h = v.centres[0], v.half_sizes[0]
        signs = np.array([[a, b, d] for a in (-1, 1) for b in (-1, 1) for d in (-1, 1)], float)
        corners = c + signs * h
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
        polys = [[corners[i] for i in f] for f in faces]
        ax.add_collection3d(
            Poly3DCollection(
                polys,
                facecolors=_rgba(v.colours, 1)[0],
                edgecolors="black",
                linewidths=0.3,
                zorder=3,
            )
        )
        return
    c = v.centres[0]
    radius = float(v.half_sizes[0][0]) if isinstance(v, Ellipsoids) else float(v.radii[0])
    ax.scatter(
        [c[0]],
        [c[1]],
        [c[2]],
        s=(radius * 0.9) ** 2 / 4,
        c=_rgba(v.colours, 1),
        edgecolors="black",
        depthshade=False,
        zorder=3,
    )
