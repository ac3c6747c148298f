"""The simulator's view feed: what only a simulation can show, as viewer records.

:class:`SimViewFeed` is a :class:`~sim.run_watch.RunWatcher`. Attached to a
closed-loop run it builds a :class:`~tilenet.viewer.tap.ViewTap` (the
coordinator's events and the records below, to the scene and into the run's
recording) and writes, without adding a timer to the run:

* ``scene`` once: the geometry and every object (kind, size, start, targets);
* ``plates`` at every pose update of the surface loop (the pose rate): every
  tile's *measured* joint angles (what its encoders read, tile frame) and its
  current setpoint (rad) — the viewer draws the plates by forward kinematics;
* ``objects`` every time the tracker samples (the tracker rate): every
  physics object's true centroid (mm, array frame);
* ``sheet`` every ``sheet_period_s``: the sheet's strips and centre pieces from
  :meth:`~sim.physics.SurfacePhysics.sheet_mesh` (plates are left out: they
  are drawn from the measured angles), vertices rounded to 0.1 mm, faces only
  when they change;
* ``target`` when a controller is given a new target (the legs of a cycle).

``pacer`` (optional :class:`~tilenet.viewer.pacing.WallClockPacer`) is called
at every pose update, so a virtual-time run can be watched at a chosen speed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.physics import object_spec
from sim.run_watch import RunParts
from tilenet.viewer.pacing import WallClockPacer
from tilenet.viewer.scene import Scene
from tilenet.viewer.tap import ViewTap

__all__ = ["SimViewFeed"]

_PLATE_KIND = 0


class SimViewFeed:
    """Feeds ``scene`` from a closed-loop run (see the module docstring).

    ``sheet_period_s``: simulated seconds between sheet meshes (0 or inf: none).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        sheet_period_s: float = 0.2,
        pacer: WallClockPacer | None = None,
    ) -> None:
        self.scene = scene
        self.sheet_period_s = sheet_period_s if sheet_period_s > 0 else math.inf
        self.pacer = pacer
        self.tap: ViewTap | None = None
        self._parts: RunParts | None = None
        self._sheet_t = -math.inf
        self._faces: np.ndarray | None = None
        self._targets: dict[str, tuple[float, float]] = {}

    def attach(self, parts: RunParts) -> None:
        """Start watching ``parts`` (see :class:`~sim.run_watch.RunWatcher`)."""
        self._parts = parts
        session = parts.session
        self.tap = ViewTap(self.scene, recorder=parts.recorder, stats=lambda: session.stats)
        self.tap.write("scene", parts.va.now, **self._scene_fields(parts))
        self.tap.attach(parts.events)
        read_poses = parts.surface.poses

        def poses() -> Any:
            out = read_poses()
            self._on_pose_update()
            return out

        parts.surface.poses = poses
        if parts.trackers:
            tracker = parts.trackers[0]
            read_truth = tracker.state_fn

            def truth() -> Any:
                out = read_truth()
                self._on_tracker_sample()
                return out

            tracker.state_fn = truth

    def _live(self) -> tuple[RunParts, ViewTap]:
        if self._parts is None or self.tap is None:
            raise RuntimeError("SimViewFeed is not attached to a run (attach(parts) first)")
        return self._parts, self.tap

    def close(self) -> None:
        """Stop receiving events; flush the scene."""
        if self.tap is not None:
            self.tap.close()

    # ------------------------------------------------------------------ records

    @staticmethod
    def _scene_fields(parts: RunParts) -> dict[str, Any]:
        objects = []
        for ob in parts.objects:
            spec = object_spec(ob.kind)
            objects.append(
                {
                    "key": ob.key,
                    "object_id": ob.object_id,
                    "kind": str(ob.kind),
                    "height": spec.height,
                    "radius": spec.contact_radius,
                    "start": list(ob.start),
                    "targets": [list(t) for t in ob.targets],
                }
            )
        return {
            "source": "sim",
            "geometry": parts.va.geometry.model_dump(mode="json"),
            "objects": objects,
            "pose_rate_hz": parts.pose_rate_hz,
            "tracker_hz": parts.tracker_hz,
        }

    def _on_pose_update(self) -> None:
        parts, tap = self._live()
        va = parts.va
        now = va.now
        measured = va.joint_angles(measured=True)
        setpoint = np.full_like(measured, np.nan)
        for rc, agent in va.agents.items():
            last = agent.state.setpoint
            if last is not None:
                setpoint[rc] = last.theta
        tap.write(
            "plates",
            now,
            theta_measured=np.round(measured, 6).tolist(),
            theta_setpoint=np.round(setpoint, 6).tolist(),
        )
        self._check_targets(now)
        if now - self._sheet_t >= self.sheet_period_s:
            self._sheet_t = now
            self._write_sheet(now)
        if self.pacer is not None:
            self.pacer.pace(now)

    def _check_targets(self, now: float) -> None:
        parts, tap = self._live()
        for key, ctl in parts.controllers.items():
            target = (float(ctl.target[0]), float(ctl.target[1]))
            if self._targets.get(key) != target:
                self._targets[key] = target
                tap.write("target", now, object=key, x=target[0], y=target[1])

    def _write_sheet(self, now: float) -> None:
        parts, tap = self._live()
        mesh = parts.physics.sheet_mesh()
        keep = mesh.kind != _PLATE_KIND
        faces = mesh.faces[keep]
        used = np.unique(faces)
        remap = np.full(len(mesh.vertices), -1, dtype=np.intp)
        remap[used] = np.arange(len(used))
        faces = remap[faces]
        fields: dict[str, Any] = {"vertices": np.round(mesh.vertices[used], 1).tolist()}
        if self._faces is None or not np.array_equal(self._faces, faces):
            self._faces = faces
            fields["faces"] = faces.tolist()
            fields["face_kind"] = mesh.kind[keep].astype(int).tolist()
        tap.write("sheet", now, **fields)

    def _on_tracker_sample(self) -> None:
        parts, tap = self._live()
        by_id = {ob.object_id: ob.key for ob in parts.objects}
        items = []
        for oid, st in parts.physics.objects().items():
            p = st.position
            items.append(
                {
                    "key": by_id.get(oid, str(oid)),
                    "x": round(float(p[0]), 3),
                    "y": round(float(p[1]), 3),
                    "z": round(float(p[2]), 3),
                    "on_array": bool(st.on_array),
                }
            )
        if items:
            tap.write("objects", parts.va.now, objects=items)
