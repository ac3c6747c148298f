"""A controller for rolling objects: the material as the road, the tiles' tilt as the brake.

The paper ("Object Manipulation Experiments"): the ball "translates entirely
within the inter-tile material. Local deformation of the compliant layer
drives the object outward, after which it returns toward the central region
by the collaborative tilt of the two adjoining tiles"; rolling objects went
more efficiently through the material, sliders more reliably tile to tile.
The paper's canonical table, made for sliders, throws a ball: its
CENTRE → INTER_TILE row lowers the strip's two tiles to r = 10 mm, and a
ball rolling down into that chute runs the length of the strip and off its
open end before the 0.5 s dwell confirms the entry (docs/results.md). So this
controller keeps the paper's state machine (:class:`Controller`: dwell,
route, centring, stuck → vibrate, reached) and replaces the moves a ball
cannot survive. Every plate tilt here is the plate's slope ("down toward" a
direction), whatever the pose table's φ reading:

* **strip S → centre C** (*return*): each of C's four tiles slopes down along
  its diagonal toward C's middle by :attr:`RollingGains.return_rad` — a
  funnel: the two tiles of S tip the ball back toward the centre (the
  collaborative tilt of the two adjoining tiles) and the two far tiles raise
  the far strips' open ends, so a ball that drops into the centre's bowl
  rolls to and fro and comes to rest there instead of running out the far
  side (on the simulated sheet the bare rubber of the centre hangs as a bowl
  the ball sinks ~50 mm into);
* **centre C → strip S** (*drive*): S's two tiles go down toward
  :attr:`~RollingGains.drive_r_mm` sloping down toward C by
  :attr:`~RollingGains.drive_brake_rad` (the strip is below the bowl's rim
  but rises to its open end, so the ball climbs into it and stops), C's two
  other tiles slope down toward S by :attr:`~RollingGains.drive_push_rad`;
  the drive grows from nothing over :attr:`~RollingGains.drive_ramp_s`, so
  the ball leaves at the least push that moves it, and after
  :attr:`~RollingGains.stuck_s` the paper's 10 Hz vibration (about the full
  drive) shakes it out of its dimple;
* **tile → strip**: both of the strip's tiles slope down toward it (a V,
  :attr:`~RollingGains.trough_rad`) and along it toward the array's middle
  (:attr:`~RollingGains.trough_hold_rad`), ramped;
* **strip → tile**: the receiving tile goes down toward
  :attr:`~RollingGains.climb_r_mm` sloping gently back toward the strip, the
  strip's other tile pushes toward it, ramped;
* **on a tile** (centring and positioning): a ball on a tilted plate
  accelerates at 5/7·g·sin θ with no friction to stop it, and the tile takes
  ~0.3 s to change its tilt, so the paper's PID (gains for sliders that stick
  until the tilt passes their friction angle) throws it; here a PD acts on the
  ball's position predicted :attr:`~RollingGains.lookahead_s` ahead, with a
  small tilt limit.

Its own dwell (:meth:`RollingController.dwell_s`): a ball does not stop in a
strip, so entering one counts after :attr:`~RollingGains.strip_dwell_s`.
Region costs (its planner): entering a tile from the material costs
:attr:`~RollingGains.tile_entry_cost` × its distance, so routes stay in the
material, where the paper's ball went. Chosen per object class:
:func:`tilenet.control.controller_name_for` gives it to the kinds in
:data:`tilenet.control.registry.ROLLING_KINDS` (the sphere).

The gains are this controller's choices, not physics, picked on the simulated
sheet (:mod:`sim.physics.deformable`) in three one-lap trials of the sphere's
material cycle (docs/results.md lists them) and to be checked on the real
array; the physical parameters were not touched.

Frames and units: array frame (x east, y north), mm, rad, s. Plate tilts
here are the plate's slope; the wire's φ (polar angle of O_E) is half of
it under the mirror plate model, the same under the paper's.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.control.commands import CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.interface import ControllerContext
from tilenet.control.phases import StepResult
from tilenet.control.state_machine import Controller
from tilenet.planning import RegionPlanner
from tilenet.regions import RegionId, RegionKind, RegionPartition
from tilenet.tracking.base import TrackingState, TrackSample

__all__ = ["RollingController", "RollingGains", "rolling_controller"]

FloatArray = npt.NDArray[np.float64]
_NEUTRAL_R = float(NEUTRAL_POSE[2])


class RollingGains(BaseModel):
    """The rolling controller's choices (see the module docstring); plate tilts in rad."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    #: Drive (centre → strip): the strip's two tiles go down to this height (mm) ...
    drive_r_mm: float = Field(40.0, ge=10, le=90)
    #: ... and slope down toward the centre by this much (the strip rises to its open end).
    drive_brake_rad: float = Field(0.15, ge=0, le=0.5)
    #: ... while the centre's two other tiles slope down toward the strip.
    drive_push_rad: float = Field(0.3, ge=0, le=0.5)
    #: The drive grows from nothing to the above over this long (s) after the
    #: move starts, so a ball leaves the centre at the least push that moves it.
    drive_ramp_s: float = Field(3.0, ge=0)
    #: Return (strip → centre) and hold: every tile of the block slopes down
    #: along its diagonal toward the centre's middle by this much (a funnel).
    return_rad: float = Field(0.15, ge=0, le=0.5)
    #: Tile → strip: both strip tiles slope down toward the strip by this much.
    trough_rad: float = Field(0.15, ge=0, le=0.5)
    #: ... and along it, down toward the array's middle, by this much (the
    #: strip rises to its open end: a ball does not run out along it).
    trough_hold_rad: float = Field(0.1, ge=0, le=0.5)
    #: Strip → tile: the receiving tile goes down to this height (mm) and slopes
    #: down toward the strip by the first; the strip's other tile pushes by the second.
    climb_r_mm: float = Field(40.0, ge=10, le=90)
    climb_brake_rad: float = Field(0.1, ge=0, le=0.5)
    climb_push_rad: float = Field(0.3, ge=0, le=0.5)
    #: Moving this long (s) without leaving the region → vibrate (the paper's
    #: unsticking, rule 4): sooner than a slider's, once the drive is at full level.
    stuck_s: float = Field(3.5, gt=0)
    #: Seconds a rolling object must stay in a strip to count as entered.
    strip_dwell_s: float = Field(0.15, ge=0)
    #: Ball on a tile: plate tilt (rad) per mm of predicted error, and per mm/s.
    kp_rad_per_mm: float = Field(3e-4, ge=0)
    kd_rad_s_per_mm: float = Field(6e-4, ge=0)
    lookahead_s: float = Field(0.3, ge=0)
    tilt_max_rad: float = Field(0.08, gt=0, le=0.5)
    #: The object's velocity from its positions over this long (s).
    velocity_window_s: float = Field(0.1, gt=0)
    #: Cost multiplier of entering a tile from the material.
    tile_entry_cost: float = Field(5.0, ge=1)


class RollingController(Controller):
    """The paper's machine with the rolling moves of the module docstring.

    ``partition``, ``target``, ``config`` as :class:`Controller`; ``gains``
    this controller's own (defaults: :class:`RollingGains`). Unless
    ``planner`` is given, plans with the config's weights with tile entries
    from the material made :attr:`RollingGains.tile_entry_cost` × dearer.
    """

    def __init__(
        self,
        partition: RegionPartition,
        target: tuple[float, float],
        config: ControllerConfig | None = None,
        *,
        gains: RollingGains | None = None,
        planner: RegionPlanner | None = None,
    ) -> None:
        self.gains = gains = gains or RollingGains()
        cfg = (config or ControllerConfig()).model_copy(update={"stuck_s": gains.stuck_s})
        if planner is None:
            weights = cfg.planning
            transition = weights.transition.model_copy(
                update={
                    "inter_tile_to_tile": weights.transition.inter_tile_to_tile
                    * gains.tile_entry_cost
                }
            )
            planner = RegionPlanner(
                partition, weights.model_copy(update={"transition": transition})
            )
        super().__init__(partition, target, cfg, planner=planner)
        self._mirror = self.pose_map.plate_model == "mirror"
        #: Recent (t, x, y) samples, for the object's velocity.
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=64)
        self._rolling_moves: dict[tuple[RegionId, RegionId, bool, float], CommandSet] = {}
        #: The loop time of the step being taken (s).
        self._now = 0.0

    # -- the step: remember where the object was ----------------------------------

    def step(self, now: float, sample: TrackSample | None, tracking: TrackingState) -> StepResult:
        if tracking.tracking and sample is not None and sample.valid:
            self._recent.append((now, sample.x, sample.y))
        self._now = now
        return super().step(now, sample, tracking)

    def dwell_s(self, region: RegionId) -> float:
        """:attr:`RollingGains.strip_dwell_s` in a strip (a ball does not stop
        there), the config's dwell elsewhere."""
        if region.kind is RegionKind.INTER_TILE:
            return self.gains.strip_dwell_s
        return self.config.dwell_s

    def velocity(self) -> tuple[float, float]:
        """The object's (vx, vy) mm/s over the last :attr:`RollingGains.velocity_window_s`."""
        if len(self._recent) < 2:
            return (0.0, 0.0)
        t1, x1, y1 = self._recent[-1]
        t0, x0, y0 = self._recent[0]
        for sample in reversed(self._recent):
            if t1 - sample[0] >= self.gains.velocity_window_s:
                t0, x0, y0 = sample
                break
        if t1 <= t0:
            return (0.0, 0.0)
        return ((x1 - x0) / (t1 - t0), (y1 - y0) / (t1 - t0))

    # -- poses --------------------------------------------------------------------

    def _tilt(self, plate_tilt: float, downhill: float, r: float = _NEUTRAL_R) -> tuple[float, ...]:
        """The wire pose of a plate sloping ``plate_tilt`` rad down toward
        direction ``downhill`` (rad, array frame) at height ``r`` mm."""
        if plate_tilt < 0:
            plate_tilt, downhill = -plate_tilt, downhill + math.pi
        phi = plate_tilt / 2 if self._mirror else plate_tilt
        return (downhill % (2 * math.pi), phi, r)

    def _centre_of(self, rid: RegionId) -> tuple[float, float]:
        return self.partition.region(rid).centre

    def _direction(self, frm: tuple[float, float], to: tuple[float, float]) -> float:
        return math.atan2(to[1] - frm[1], to[0] - frm[0])

    def transition_commands(self, current: RegionId, nxt: RegionId, *, vibrate: bool) -> CommandSet:
        """The rolling moves of the module docstring (drive, return, into a
        strip from a tile, onto a tile from a strip), ramped over
        :attr:`RollingGains.drive_ramp_s` from the move's start (at full level
        once vibrating); the paper's table for any other move (tile to tile
        diagonally does not occur: the regions alternate)."""
        kinds = (current.kind, nxt.kind)
        ramped = kinds != (RegionKind.INTER_TILE, RegionKind.CENTRE)
        ramp = self.gains.drive_ramp_s
        level = 1.0
        if ramped and not vibrate and ramp > 0:
            # Quantised so a ramp reuses a few command sets.
            level = math.ceil(min(1.0, (self._now - self.phase_since) / ramp) * 20) / 20
        key = (current, nxt, vibrate, level)
        cached = self._rolling_moves.get(key)
        if cached is not None:
            return cached
        poses = self._rolling_poses(current, nxt, level)
        if poses is None:
            return super().transition_commands(current, nxt, vibrate=vibrate)
        label = f"roll {current}→{nxt}"
        cached = CommandSet.move(poses, saturate=self.config.saturate, label=label)
        if vibrate:
            cached = self.vibrating(cached)
        self._rolling_moves[key] = cached
        return cached

    def _rolling_poses(self, current: RegionId, nxt: RegionId, level: float) -> FloatArray | None:
        """Every tile's pose for the move at ramp ``level`` ∈ [0, 1], or None
        for a move this controller leaves to the paper's table."""
        kinds = (current.kind, nxt.kind)
        if kinds == (RegionKind.CENTRE, RegionKind.INTER_TILE):
            return self._drive(current, nxt, level)
        if kinds == (RegionKind.INTER_TILE, RegionKind.CENTRE):
            return self._funnel(nxt)
        if kinds == (RegionKind.TILE, RegionKind.INTER_TILE):
            return self._into_strip(current, nxt, level)
        if kinds == (RegionKind.INTER_TILE, RegionKind.TILE):
            return self._onto_tile(current, nxt, level)
        return None

    def _into_strip(self, tile: RegionId, strip: RegionId, level: float) -> FloatArray:
        """Tile → strip: both of the strip's tiles slope down toward it by
        ``level`` × :attr:`RollingGains.trough_rad` — a V the ball rolls into
        and settles in (the far tile brakes it) — and along it toward the
        array's middle by ``level`` × :attr:`~RollingGains.trough_hold_rad`;
        the other tiles neutral."""
        g = self.gains
        s = self._centre_of(strip)
        a, b = (self._tile_centre(t) for t in strip.tiles)
        ax, ay = b[1] - a[1], -(b[0] - a[0])  # along the strip (normal to a → b)
        norm = math.hypot(ax, ay)
        x0, x1, y0, y1 = self.partition.outline
        if ax * ((x0 + x1) / 2 - s[0]) + ay * ((y0 + y1) / 2 - s[1]) < 0:
            ax, ay = -ax, -ay
        poses = self._neutral_poses.copy()
        for t in strip.tiles:
            across = self._direction(self._tile_centre(t), s)
            vx = g.trough_rad * math.cos(across) + g.trough_hold_rad * ax / norm
            vy = g.trough_rad * math.sin(across) + g.trough_hold_rad * ay / norm
            poses[t] = self._tilt(level * math.hypot(vx, vy), math.atan2(vy, vx))
        return poses

    def _onto_tile(self, strip: RegionId, tile: RegionId, level: float) -> FloatArray:
        """Strip → tile: the receiving tile goes down toward
        :attr:`RollingGains.climb_r_mm` (its edge below the strip's sag, the
        ball rolls onto it) sloping gently down toward the strip by
        :attr:`~RollingGains.climb_brake_rad` (the ball climbs it and stops);
        the strip's other tile slopes down toward the receiving one by
        :attr:`~RollingGains.climb_push_rad` — each × ``level``."""
        g = self.gains
        dest = tile.tiles[0]
        d = self._tile_centre(dest)
        s = self._centre_of(strip)
        poses = self._neutral_poses.copy()
        r = _NEUTRAL_R - level * (_NEUTRAL_R - g.climb_r_mm)
        poses[dest] = self._tilt(level * g.climb_brake_rad, self._direction(d, s), r)
        for t in strip.tiles:
            if t != dest:
                poses[t] = self._tilt(
                    level * g.climb_push_rad, self._direction(self._tile_centre(t), d)
                )
        return poses

    def _funnel(self, centre: RegionId) -> FloatArray:
        """Each of ``centre``'s tiles sloping down along its diagonal toward the
        centre's middle by :attr:`RollingGains.return_rad`, at the neutral height."""
        c = self._centre_of(centre)
        poses = self._neutral_poses.copy()
        for tile in centre.tiles:
            poses[tile] = self._tilt(
                self.gains.return_rad, self._direction(self._tile_centre(tile), c)
            )
        return poses

    def _drive(self, centre: RegionId, strip: RegionId, level: float = 1.0) -> FloatArray:
        """``strip``'s tiles at :attr:`RollingGains.drive_r_mm` sloping down toward
        ``centre`` by :attr:`~RollingGains.drive_brake_rad`; ``centre``'s other
        tiles sloping down toward the strip by :attr:`~RollingGains.drive_push_rad`."""
        g = self.gains
        c, s = self._centre_of(centre), self._centre_of(strip)
        toward_strip = self._direction(c, s)
        poses = self._neutral_poses.copy()
        for tile in centre.tiles:
            if tile in strip.tiles:
                r = _NEUTRAL_R - level * (_NEUTRAL_R - g.drive_r_mm)
                poses[tile] = self._tilt(level * g.drive_brake_rad, toward_strip + math.pi, r)
            else:
                poses[tile] = self._tilt(level * g.drive_push_rad, toward_strip)
        return poses

    def _tile_centre(self, tile: TileIndex) -> tuple[float, float]:
        return self._centre_of(RegionId.tile(*tile))

    # -- a ball on a tile -----------------------------------------------------------

    def _push(
        self,
        now: float,
        xy: tuple[float, float],
        goal: tuple[float, float],
        region: RegionId,
        label: str,
    ) -> CommandSet:
        """A PD on the plate's tilt toward ``goal``, on the position predicted
        :attr:`RollingGains.lookahead_s` ahead (module docstring)."""
        g = self.gains
        vx, vy = self.velocity()
        ex = xy[0] + vx * g.lookahead_s - goal[0]
        ey = xy[1] + vy * g.lookahead_s - goal[1]
        # Downhill toward −(kp·e + kd·v): the ball accelerates toward the goal.
        ux = -(g.kp_rad_per_mm * ex + g.kd_rad_s_per_mm * vx)
        uy = -(g.kp_rad_per_mm * ey + g.kd_rad_s_per_mm * vy)
        tilt = min(math.hypot(ux, uy), g.tilt_max_rad)
        poses = self._neutral_poses.copy()
        if tilt > 0:
            poses[region.tiles[0]] = self._tilt(tilt, math.atan2(uy, ux))
        return CommandSet.move(poses, saturate=self.config.saturate, label=f"{label} {region}")


def rolling_controller(context: ControllerContext) -> RollingController:
    """The rolling controller with its default gains (the ``rolling`` entry of
    :mod:`tilenet.control.registry`)."""
    return RollingController(context.partition, context.target, context.config)
