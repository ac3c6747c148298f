"""The Rerun backend: entity values as Rerun archetypes, live in a local web viewer or saved.

Needs the optional extra ``tilenet[viewer]`` (``rerun-sdk``); :func:`rerun_available`
tells, and :class:`ViewerUnavailable` names the extra when it is missing.

:class:`RerunBackend` logs to one ``RecordingStream`` (application id
``tilenet``) on the ``time`` timeline (a duration, s from the run's first
record), to any of:

* ``serve=True``: a gRPC server bound to 127.0.0.1 (``grpc_port``) that keeps
  the whole run in memory for late viewers, and Rerun's web viewer (the page
  and its WebAssembly, shipped in the wheel) over HTTP on ``web_port`` —
  :attr:`RerunBackend.url` is the page to open (no internet needed);
* ``save=PATH``: an ``.rrd`` file (open it with ``rerun PATH``, or read it with
  ``rerun.chunk.RrdReader``);
* ``connect=URL``: an already running viewer (``rerun`` started by hand).

A default layout (blueprint) is sent first: the 3D scene beside the distance to
target, the joint angles, the link counters and the event log.

Mapping: :class:`~tilenet.viewer.entities.Boxes` → ``Boxes3D`` (solid),
``Mesh`` → ``Mesh3D``, ``Lines`` → ``LineStrips3D``, ``Points`` → ``Points3D``,
``Ellipsoids`` → ``Ellipsoids3D``, ``Cylinders`` → ``Cylinders3D``, ``Scalars``
→ ``Scalars`` (series names logged once as static ``SeriesLines``), ``Text`` →
``TextLog``.
"""

from __future__ import annotations

import importlib
import importlib.util
import urllib.parse
from pathlib import Path
from typing import Any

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

__all__ = [
    "DEFAULT_GRPC_PORT",
    "DEFAULT_WEB_PORT",
    "RerunBackend",
    "ViewerUnavailable",
    "rerun_available",
]

DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
TIMELINE = "time"


class ViewerUnavailable(RuntimeError):
    """The viewer's extra is not installed (``pip install 'tilenet[viewer]'``)."""


def rerun_available() -> bool:
    """Whether ``rerun-sdk`` is importable."""
    return importlib.util.find_spec("rerun") is not None


def _rerun() -> Any:
    # Any: rerun is an optional extra, typed only where it is installed.
    try:
        return importlib.import_module("rerun")
    except ImportError as exc:
        raise ViewerUnavailable(
            "the viewer needs the optional extra: pip install 'tilenet[viewer]' (rerun-sdk)"
        ) from exc


def _blueprint(rr: Any) -> Any:
    rrb = rr.blueprint
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="array",
                origin="world",
                eye_controls=rrb.EyeControls3D(
                    position=(-450.0, -1100.0, 900.0),
                    look_target=(0.0, 0.0, 80.0),
                    eye_up=(0, 0, 1),
                ),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="distance to target (mm)", origin="timeline/distance"),
                rrb.TimeSeriesView(name="joint angles (rad)", origin="timeline/joints"),
                rrb.TimeSeriesView(name="link", origin=ent.LINK),
                rrb.TextLogView(name="events", origin=ent.LOG),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RerunBackend:
    """A :class:`~tilenet.viewer.entities.ViewBackend` on Rerun (see the module docstring).

    Raises :class:`ViewerUnavailable` without ``rerun-sdk``, and ``OSError``
    (address in use) when a port cannot be bound.
    """

    def __init__(
        self,
        *,
        serve: bool = False,
        save: str | Path | None = None,
        connect: str | None = None,
        grpc_port: int = DEFAULT_GRPC_PORT,
        web_port: int = DEFAULT_WEB_PORT,
        name: str = "tilenet run",
    ) -> None:
        rr = _rerun()
        self._rr = rr
        self.rec: Any = rr.RecordingStream("tilenet")
        sinks: list[Any] = []
        self.grpc_uri: str | None = None
        self.url: str | None = None
        if serve:
            server = rr.GrpcServerSink(
                bind_ip="127.0.0.1", port=grpc_port, server_memory_limit="2GiB"
            )
            self.grpc_uri = str(server.uri)
            sinks.append(server)
        if save is not None:
            sinks.append(rr.FileSink(str(save)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if not sinks:
            raise ValueError("RerunBackend needs at least one of serve, save or connect")
        self.rec.set_sinks(*sinks, default_blueprint=_blueprint(rr))
        self.rec.send_recording_name(name)
        if serve:
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.grpc_uri)
            query = urllib.parse.quote(self.grpc_uri or "", safe="")
            self.url = f"http://127.0.0.1:{web_port}/?url={query}"
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._series: set[str] = set()
        self._closed = False

    def set_time(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=t)

    def log(self, path: str, value: EntityValue, *, static: bool = False) -> None:
        if isinstance(value, Scalars) and path not in self._series:
            self._series.add(path)
            self.rec.log(path, self._rr.SeriesLines(names=list(value.names)), static=True)
        self.rec.log(path, self._archetype(value), static=static)

    def _archetype(self, v: EntityValue) -> Any:
        rr = self._rr
        solid = rr.components.FillMode.Solid
        if isinstance(v, Boxes):
            return rr.Boxes3D(
                centers=v.centres,
                half_sizes=v.half_sizes,
                quaternions=v.quaternions,
                colors=v.colours,
                labels=list(v.labels) or None,
                show_labels=False,
                fill_mode=solid if v.solid else None,
            )
        if isinstance(v, Mesh):
            return rr.Mesh3D(
                vertex_positions=v.vertices,
                triangle_indices=v.faces,
                vertex_colors=v.vertex_colours,
            )
        if isinstance(v, Lines):
            return rr.LineStrips3D(
                list(v.strips), colors=v.colours, radii=v.radius, labels=list(v.labels) or None
            )
        if isinstance(v, Points):
            return rr.Points3D(
                v.positions, colors=v.colours, radii=v.radius, labels=list(v.labels) or None
            )
        if isinstance(v, Ellipsoids):
            return rr.Ellipsoids3D(
                centers=v.centres, half_sizes=v.half_sizes, colors=v.colours, fill_mode=solid
            )
        if isinstance(v, Cylinders):
            return rr.Cylinders3D(
                lengths=v.lengths,
                radii=v.radii,
                centers=v.centres,
                colors=v.colours,
                fill_mode=solid,
            )
        if isinstance(v, Scalars):
            return rr.Scalars(list(v.values))
        if isinstance(v, Text):
            level = {"warning": rr.TextLogLevel.WARN, "error": rr.TextLogLevel.ERROR}
            return rr.TextLog(v.text, level=level.get(v.level, rr.TextLogLevel.INFO))
        raise TypeError(f"no Rerun archetype for {type(v).__name__}")

    def flush(self) -> None:
        self.rec.flush()

    def close(self) -> None:
        """Flush; a saved file is complete afterwards. A served viewer stays up while
        the process runs (the caller decides how long)."""
        if self._closed:
            return
        self._closed = True
        self.rec.flush()

    def shutdown(self) -> None:
        """Close every sink (the served viewer goes away)."""
        self.close()
        self.rec.disconnect()
