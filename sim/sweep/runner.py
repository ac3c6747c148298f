"""One run of a sweep, from its parameters alone (what a worker process executes).

:func:`build_spec` turns a job's ``params`` (:mod:`sim.sweep.spec`) into a
:class:`~sim.closed_loop.SimRunSpec` (one object) or a
:class:`~sim.multi_loop.MultiRunSpec` (several); :func:`run_job` runs it in
virtual time and returns a JSON-able summary: the outcome (reached, times,
phases, path, final position; for several objects every object's outcome, the
coordination figures and the record's checks), the object trajectory (one
object; x, y mm at the record rate) and the wall time. Everything here is a
plain function of ``params``, so a process pool and a Ray cluster run the
same thing, and a run gives the same outcome wherever it runs.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Mapping
from typing import Any

from sim.closed_loop import SimRunSpec, simulate
from sim.multi_checks import trajectories
from sim.multi_loop import MultiRunSpec, simulate_multi
from sim.physics import ObjectKind, object_spec
from tilenet.control import ControllerConfig
from tilenet.tasks import FleetTask

__all__ = ["build_spec", "run_job"]


def build_spec(params: Mapping[str, Any]) -> SimRunSpec | MultiRunSpec:
    """The run ``params`` describe (not validated: call ``.validate()``)."""
    rows, cols = (int(v) for v in params["array"])
    controller = ControllerConfig.model_validate(params["controller"])
    common: dict[str, Any] = {
        "rows": rows,
        "cols": cols,
        "seed": int(params["seed"]),
        "physics": params["physics"],
        "phi_meaning": params["phi_meaning"],
        "controller": controller,
        "timeout_s": float(params["timeout_s"]),
        "pose_rate_hz": float(params["pose_rate_hz"]),
        "noise_mm": float(params["noise_mm"]),
        "latency_s": float(params["latency_s"]),
        "tracker_hz": float(params["tracker_hz"]),
    }
    if params["kind"] == "several":
        return MultiRunSpec(
            task=FleetTask.model_validate(params["fleet"]),
            one_at_a_time=bool(params["one_at_a_time"]),
            label=str(params["label"]),
            **common,
        )
    kind = ObjectKind(params["object"])
    obj = params.get("object_params")
    return SimRunSpec(
        object=kind,
        start=(float(params["start"][0]), float(params["start"][1])),
        targets=tuple((float(x), float(y)) for x, y in params["targets"]),
        task=str(params["task_label"]),
        object_params=None if not obj else dataclasses.replace(object_spec(kind), **obj),
        controller_name=params.get("controller_name"),
        **common,
    )


def run_job(params: Mapping[str, Any]) -> dict[str, Any]:
    """Run ``params`` in virtual time; the summary (see the module docstring)."""
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    wall0 = time.perf_counter()
    spec = build_spec(params)
    if isinstance(spec, MultiRunSpec):
        multi = simulate_multi(spec)
        records = [json.loads(line) for line in multi.record.splitlines()]
        paths = trajectories(records, every=4)  # 5 Hz is enough to draw them
        out: dict[str, Any] = {
            "reached": multi.outcome.all_reached,
            "objects_reached": multi.outcome.reached,
            "objects": len(multi.outcome.objects),
            "time_s": multi.time_s,
            "makespan_s": multi.outcome.makespan_s,
            "outcome": multi.outcome.to_dict(),
            "per_object": [o.to_dict() for o in multi.outcome.objects],
            "checks": multi.checks.to_dict(),
            "trajectories": {
                str(k): [[round(x, 1), round(y, 1)] for _, x, y in v] for k, v in paths.items()
            },
        }
    else:
        res = simulate(spec)
        legs = res.legs
        out = {
            "reached": res.reached,
            "legs_reached": sum(leg.reached for leg in legs),
            "legs": len(spec.targets),
            "time_s": res.time_s,
            "last_phase": legs[-1].phase if legs else None,
            "last_reason": legs[-1].reason if legs else None,
            "saturated": res.saturated,
            "poses_taken": res.poses_taken,
            "final_position": list(res.final_position),
            "path": res.path,
            "phi_meaning": spec.controller_config().load_table().phi_meaning,
            "trajectory_xy": [[float(r[1]), float(r[2])] for r in res.trajectory],
        }
    out["wall_s"] = time.perf_counter() - wall0
    return out
