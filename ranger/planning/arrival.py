"""What the robot does once the local planner has brought it to its target.

A frontier is visited; an object is faced, then checked by its foot (monocular depth that
bled in front of an object puts it too near), and a goal stops, an object to verify is
looked at until the object map's counters confirm or reject it. `Arrival` holds the state
of those steps for the target at hand (closing steps left, looks taken).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from ranger.envs.base import Action
from ranger.mapping.grids import OccupancyGrids
from ranger.mapping.ground_contact import GroundContactConfig, SeenFoot, foot_ahead
from ranger.mapping.object_map import MappedObject, ObjectMap
from ranger.planning.fmm import LEVEL_PITCH_RAD, Pose2D, turn_toward
from ranger.planning.high_level import BanReason, HierarchicalPlanner, Mode, Target, TargetKey

_FACE_TOLERANCE_RAD = math.radians(25)
_LOW_OBJECT_M = 0.45  # objects centred below this are looked at with the camera tilted down


class Arrival:
    """Arrival behaviour at a target. contact: the foot check (ground_contact's config);
    verify_looks: turns spent looking at an object to verify before it is given up (one
    that the map puts beside the robot but behind a wall is never in view); tau_obs: the
    planner's in-view count for a verdict (twice it ends the looks); radius_m: the body
    radius for the step-closer clearance check."""

    def __init__(
        self, contact: GroundContactConfig, verify_looks: int, tau_obs: int, radius_m: float
    ) -> None:
        self.contact = contact
        self.verify_looks = verify_looks
        self.tau_obs = tau_obs
        self.radius_m = radius_m
        self._closing_steps = 0
        # the foot those steps go to: the latest seen out of range for this target
        self._closing_xy: tuple[float, float] | None = None
        self._close_key: TargetKey | None = None
        self._close_rounds = 0
        self._close_confirmed = False  # the latest look saw the target's foot in range
        self._look_key: TargetKey | None = None  # the target the verification looks are for
        self._looks = 0

    def act(
        self,
        pose: Pose2D,
        target: Target,
        step: int,
        planner: HierarchicalPlanner,
        objects: ObjectMap,
        grids: OccupancyGrids,
        feet: Sequence[SeenFoot],
        blocked: bool = False,
    ) -> Action | None:
        """At a target: face it, then stop (goal), look closer (verify) or move on
        (frontier). None: nothing more to do here (the planner picks anew). step: the
        navigator's step count (it sets the side of the verification looks); blocked: the
        latest action was a forward move that did not happen."""
        if target.mode == Mode.EXPLORE:
            planner.ban(target.key, BanReason.VISITED)
            return None
        turn = turn_toward(pose, target.xy[0], target.xy[1], _FACE_TOLERANCE_RAD)
        # closing in on the target's foot faces the foot, which may lie off its mapped centre
        closing = target.key == self._close_key and self._closing_steps > 0
        if turn is not None and not closing:
            if target.mode == Mode.VERIFY and target.key == self._look_key:
                # a turn back to face it between the looks is a look too: each look's 30
                # degree turn falls outside the 25 degree tolerance, so every other step
                # faced it again, uncounted, and the looks took twice verify_looks steps
                self._looks += 1
            return turn
        o = objects.get(target.object_id) if target.object_id is not None else None
        if self.contact.enabled and o is not None and target.mode in (Mode.GOAL, Mode.NAVIGATE):
            action = self._close_in(pose, o, target.key, grids, feet, blocked)
            if action is not None:
                return action
            if not self._close_confirmed and planner.approach_closer(o.id, self._closing_xy):
                self._close_key = None  # the closer arrival gets its own looks
                return None
        if target.mode == Mode.NAVIGATE or (
            target.mode == Mode.GOAL and (o is None or not o.unverified)
        ):
            return Action.STOP
        # verification (a weak detection, or an object only a video showed): look down at
        # low objects, otherwise keep looking until the counters confirm it (it becomes a
        # goal) or reject it (blacklisted)
        if o is not None and o.center[2] < _LOW_OBJECT_M and pose.pitch_rad > -LEVEL_PITCH_RAD:
            return Action.LOOK_DOWN
        if target.key != self._look_key:
            self._look_key, self._looks = target.key, 0
        self._looks += 1
        if o is not None and (o.n_in_view >= self.tau_obs * 2 or self._looks > self.verify_looks):
            planner.ban(target.key, BanReason.NOT_CONFIRMED)
            if o.unverified:
                objects.remove(o.id)  # a video's object that is not (or no longer) there
            return None
        return Action.TURN_LEFT if (step // 2) % 2 == 0 else Action.TURN_RIGHT

    def _close_in(
        self,
        pose: Pose2D,
        o: MappedObject,
        key: TargetKey,
        grids: OccupancyGrids,
        feet: Sequence[SeenFoot],
        blocked: bool,
    ) -> Action | None:
        """Arrived by the map: check the distance by the object's foot. Monocular depth that
        bled in front of an object (or a stand-in placed from afar) puts it too near, and
        level, a foot closer than ~1.4 m is below the image. So: look down; if the foot is
        farther than close_in_m, look up, face it (it may lie off the object's mapped centre)
        and step forward the steps that distance takes (level, where tracking sees the
        steps), unless the body would touch a mapped obstacle one step ahead or a step was
        refused (blocked: what stopped it is not in the map, or is the object's own points,
        which the clearance check lets pass; pushing on gets no nearer); then look again
        (max_close_rounds looks per target). The foot is the latest seen ahead of the
        target or of its label (foot_ahead); one still out of range at the end is what the
        planner's closer approach heads for (approach_closer). None: stop here."""
        c = self.contact
        if key != self._close_key:
            self._close_key, self._close_rounds, self._closing_steps = key, 0, 0
            self._close_confirmed = False
            self._closing_xy = None
        if blocked:
            self._closing_steps = 0
        if self._closing_steps > 0:
            if pose.pitch_rad < -LEVEL_PITCH_RAD:
                return Action.LOOK_UP
            assert self._closing_xy is not None  # set with the steps
            if c.face_foot_rad is not None:
                turn = turn_toward(pose, *self._closing_xy, c.face_foot_rad)
                if turn is not None:
                    return turn
            r, col = grids.to_cell(
                pose.x_m + c.forward_step_m * math.cos(pose.yaw_rad),
                pose.y_m + c.forward_step_m * math.sin(pose.yaw_rad),
            )
            if self._body_clear(grids, r, col, o):
                self._closing_steps -= 1
                return Action.MOVE_FORWARD
            self._closing_steps = 0
        if pose.pitch_rad > -LEVEL_PITCH_RAD:
            if self._close_rounds >= c.max_close_rounds:
                return None
            self._close_rounds += 1
            return Action.LOOK_DOWN
        foot = foot_ahead(feet, pose.x_m, pose.y_m, pose.yaw_rad, o.id, o.label, c)
        if foot is None:
            self._close_confirmed = False
            return None
        range_m = math.hypot(foot.xy_m[0] - pose.x_m, foot.xy_m[1] - pose.y_m)
        self._close_confirmed = range_m <= c.close_in_m
        if range_m > c.close_in_m:
            self._closing_steps = math.ceil((range_m - c.close_in_m) / c.forward_step_m)
            self._closing_xy = foot.xy_m
            return Action.LOOK_UP
        return None

    def _body_clear(self, g: OccupancyGrids, row: int, col: int, o: MappedObject) -> bool:
        """Whether the body (radius, no planner margin) centred on cell (row, col) touches no
        obstacle cell other than the object's own: depth that bled in front of the object
        put its points (and obstacles) nearer than the foot now seen."""
        res = g.config.resolution_m
        k = math.ceil(self.radius_m / res)
        h, w = g.shape
        if not (k <= row < h - k and k <= col < w - k):
            return False
        win = (slice(row - k, row + k + 1), slice(col - k, col + k + 1))
        obst = g.obstacle[win].copy()
        rows, cols, ok = g.cells_of(o.points)
        rows, cols = rows[ok] - (row - k), cols[ok] - (col - k)
        inside = (rows >= 0) & (rows <= 2 * k) & (cols >= 0) & (cols <= 2 * k)
        own = np.zeros(obst.shape, dtype=np.uint8)
        own[rows[inside], cols[inside]] = 1
        obst &= ~cv2.dilate(own, np.ones((3, 3), np.uint8)).astype(bool)
        rr, cc = np.nonzero(obst)
        return not bool((np.hypot(rr - k, cc - k) * res <= self.radius_m).any())
