"""Low-level planner: Fast Marching (scikit-fmm) to a goal set, next sub-goal, one action."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import skfmm

from ranger.envs.base import Action
from ranger.mapping.grids import OccupancyGrids


@dataclass(frozen=True)
class LocalPlannerConfig:
    """radius_m: body radius used to inflate obstacles (plus inflation_margin_m);
    subgoal_m: how far along the path the sub-goal is taken; turn_tolerance_deg: heading
    error above which the robot turns instead of moving; crop_margin_m: planning window
    beyond the explored area; reached_m: travel distance at which the goal counts as reached.
    Beyond subgoal_min_m along the path the sub-goal must be in straight-line sight (no cell
    of the line within radius_m of an obstacle), so that a turn is not cut at a corner;
    closer than that a sub-goal would give the heading no direction (a point a few
    centimetres away in a cluttered monocular map swings the robot between turns).
    clearance_ramp_m: when positive, the path (not the travel distances the planners
    compare) is traced through a field whose speed falls from 1, at this much clearance
    beyond the inflation, to clearance_min_speed at the inflation: the shortest path hugs
    the inflated obstacles, where a few centimetres of map or actuation error is a bump.
    relaxed_radii_m: the clearances (meters, largest first) that the fallbacks for a robot
    that reaches nothing with the full inflation try in turn (see traversible): a monocular
    map's speckles leave passages the body cannot take at the smallest, and a path through
    one opened and closed from one step to the next."""

    radius_m: float = 0.18
    inflation_margin_m: float = 0.03
    subgoal_m: float = 0.5
    subgoal_min_m: float = 0.25
    turn_tolerance_deg: float = 18.0
    crop_margin_m: float = 1.5
    reached_m: float = 0.1
    escape_radius_m: float = 0.35
    escape_clearance_m: float = 0.08
    relaxed_radii_m: tuple[float, ...] = (0.15,)
    clearance_ramp_m: float = 0.0
    clearance_min_speed: float = 0.5

    def __post_init__(self) -> None:
        if self.clearance_ramp_m < 0:
            raise ValueError(f"clearance_ramp_m must be >= 0, got {self.clearance_ramp_m}")
        radii = self.relaxed_radii_m
        full = self.radius_m + self.inflation_margin_m
        if any(r <= 0 or r >= full for r in radii) or list(radii) != sorted(radii, reverse=True):
            raise ValueError(
                f"relaxed_radii_m must decrease and lie in (0, {full:.3f}) m, got {radii}"
            )
        if not 0 < self.clearance_min_speed <= 1:
            raise ValueError(
                f"clearance_min_speed must be in (0, 1], got {self.clearance_min_speed}"
            )


@dataclass(frozen=True, eq=False)
class LocalPlan:
    """action is None when the goal cannot be reached; distance_m is the travel distance
    on the map (inf when unreachable); subgoal_xy: the point the action heads for (world
    x, y in meters)."""

    action: Action | None
    distance_m: float
    reached: bool
    subgoal_xy: tuple[float, float] | None


#: a camera pitch within this of level (radians) counts as level
LEVEL_PITCH_RAD = 0.1


@dataclass(frozen=True)
class Pose2D:
    """Robot pose on the map: meters and radians (yaw CCW from +x, pitch up positive)."""

    x_m: float
    y_m: float
    yaw_rad: float
    pitch_rad: float = 0.0

    @classmethod
    def from_T_world_cam(cls, T: np.ndarray) -> Pose2D:
        f = T[:3, 2]
        return cls(
            float(T[0, 3]),
            float(T[1, 3]),
            math.atan2(float(f[1]), float(f[0])),
            math.asin(float(np.clip(f[2], -1, 1))),
        )


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def descend(field: np.ndarray, start: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from start down a distance field (8-neighbour steepest descent) to a zero cell,
    or to a cell with no lower neighbour."""
    path = [start]
    r, c = start
    h, w = field.shape
    for _ in range(h * w):
        if field[r, c] == 0.0:
            break
        best, nxt = field[r, c], None
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and field[rr, cc] < best:
                    best, nxt = field[rr, cc], (rr, cc)
        if nxt is None:
            break
        r, c = nxt
        path.append(nxt)
    return path


def line_free(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether every cell on the straight segment from cell a to cell b (row, col) is free
    (cells outside the grid are not)."""
    n = 2 * max(abs(b[0] - a[0]), abs(b[1] - a[1])) + 1
    rr = np.rint(np.linspace(a[0], b[0], n)).astype(int)
    cc = np.rint(np.linspace(a[1], b[1], n)).astype(int)
    h, w = free.shape
    if rr.min() < 0 or cc.min() < 0 or rr.max() >= h or cc.max() >= w:
        return False
    return bool(free[rr, cc].all())


def turn_toward(pose: Pose2D, x_m: float, y_m: float, tolerance_rad: float) -> Action | None:
    """The turn that faces (x, y), or None when already within tolerance."""
    err = wrap_angle(math.atan2(y_m - pose.y_m, x_m - pose.x_m) - pose.yaw_rad)
    if abs(err) <= tolerance_rad:
        return None
    return Action.TURN_LEFT if err > 0 else Action.TURN_RIGHT


def _widened(mask: np.ndarray) -> np.ndarray:
    """mask grown by one cell to each side (a 3x3 cross)."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


class FMMPlanner:
    """Closed-loop planner: recomputed from the current maps at every step."""

    def __init__(self, config: LocalPlannerConfig | None = None) -> None:
        self.config = config or LocalPlannerConfig()

    def standable(self, grids: OccupancyGrids) -> np.ndarray:
        """Cells clear of the obstacles inflated by the body radius plus the margin."""
        c = self.config
        return grids.clearance_m() > c.radius_m + c.inflation_margin_m

    def traversible(
        self, grids: OccupancyGrids, pose: Pose2D, relaxed: int = 0, retrace: bool = False
    ) -> np.ndarray:
        """Where the robot's centre may go. relaxed: with k > 0, inflate by the k-th of
        relaxed_radii_m instead (the fallbacks when nothing is reachable with the full
        inflation; ValueError past the last); retrace: all of the path
        walked, collision marks or not (the last way out of a pocket: a tight doorway's
        frame, clipped on the way in, marks the path through it). The path walked is
        traversible, widened by a cell, except near collision marks when not retracing."""
        c = self.config
        clear = grids.clearance_m()
        if relaxed < 0 or relaxed > len(c.relaxed_radii_m):
            raise ValueError(
                f"relaxed must be 0..{len(c.relaxed_radii_m)} (relaxed_radii_m), got {relaxed}"
            )
        trav = clear > c.relaxed_radii_m[relaxed - 1] if relaxed else self.standable(grids)
        # the path walked is traversible whatever the map says, but not where a bump since
        # showed the body cannot go: a pose that predicted a move the bump stopped put the
        # path there, and the robot pushed on into the same obstacle for dozens of steps.
        # Retracing, the marks count for nothing (the caller bounds the bumps spent so).
        # The path is stamped 8-connected and the marching only steps to the 4 side
        # neighbours, so it is widened by a cell: a diagonal run of single cells led
        # nowhere, and a doorway the map inflates shut closed behind the robot
        walked = _widened(grids.visited)
        trav |= walked if retrace else walked & ~grids.near_marks(c.radius_m)
        # the robot stands where it is: when the inflation says its own cell is blocked, let
        # it leave through nearby cells that are no closer to obstacles than it is now
        r, col = grids.to_cell(pose.x_m, pose.y_m)
        if 0 <= r < grids.shape[0] and 0 <= col < grids.shape[1] and not trav[r, col]:
            k = int(round(c.escape_radius_m / grids.config.resolution_m))
            h, w = grids.shape
            win = (
                slice(max(r - k, 0), min(r + k + 1, h)),
                slice(max(col - k, 0), min(col + k + 1, w)),
            )
            rr, cc = np.mgrid[win]
            near = (rr - r) ** 2 + (cc - col) ** 2 <= k * k
            here = float(clear[r, col])
            trav[win] |= near & (clear[win] >= max(here - 0.01, c.escape_clearance_m))
        trav[max(r - 1, 0) : r + 2, max(col - 1, 0) : col + 2] = True
        return trav

    def reach_field(
        self,
        grids: OccupancyGrids,
        pose: Pose2D,
        relaxed: int = 0,
        include: np.ndarray | None = None,
        retrace: bool = False,
    ) -> np.ndarray:
        """Travel distance (meters) from the robot to every cell over traversible cells (FMM,
        within the observed area plus a margin, widened to cover `include` when given, e.g. a
        goal outside the map); inf where unreachable. relaxed, retrace: as traversible."""
        rs, cs = grids.window(self.config.crop_margin_m)
        if include is not None and include.any():
            rows, cols = np.nonzero(include)
            m = int(round(self.config.crop_margin_m / grids.config.resolution_m))
            h, w = grids.shape
            rs = slice(
                max(min(rs.start, int(rows.min()) - m), 0),
                min(max(rs.stop, int(rows.max()) + m + 1), h),
            )
            cs = slice(
                max(min(cs.start, int(cols.min()) - m), 0),
                min(max(cs.stop, int(cols.max()) + m + 1), w),
            )
        trav = self.traversible(grids, pose, relaxed, retrace)[rs, cs]
        full = np.full(grids.shape, np.inf)
        r, c = grids.to_cell(pose.x_m, pose.y_m)
        lr, lc = r - rs.start, c - cs.start
        if not (0 <= lr < trav.shape[0] and 0 <= lc < trav.shape[1]):
            return full
        src = np.zeros(trav.shape, dtype=bool)
        src[lr, lc] = True
        phi = np.where(src, -1.0, 1.0)
        res = grids.config.resolution_m
        try:
            d = skfmm.distance(np.ma.MaskedArray(phi, mask=~trav), dx=res)
        except ValueError:
            return full
        vals = np.ma.filled(d, np.inf) + res / 2
        vals = np.where(trav & np.isfinite(vals), vals, np.inf)
        vals[lr, lc] = 0.0
        full[rs, cs] = vals
        return full

    def path_field(
        self, grids: OccupancyGrids, pose: Pose2D, reach: np.ndarray, goal_m: float
    ) -> np.ndarray:
        """The field the path to a goal goal_m away is traced down: reach itself, or with
        clearance_ramp_m the travel time (meters at full speed) from the robot over the
        same reachable cells, slower near obstacles."""
        c = self.config
        if c.clearance_ramp_m <= 0:
            return reach
        # the shortest path takes at most goal_m / min_speed, so no cell of the quickest
        # one lies farther than that from the robot
        ok = reach <= goal_m / c.clearance_min_speed + grids.config.resolution_m
        rows, cols = np.nonzero(ok)
        if len(rows) < 2:
            return reach
        rs = slice(int(rows.min()), int(rows.max()) + 1)
        cs = slice(int(cols.min()), int(cols.max()) + 1)
        trav = ok[rs, cs]
        inflation = c.radius_m + c.inflation_margin_m
        ramp = np.clip((grids.clearance_m()[rs, cs] - inflation) / c.clearance_ramp_m, 0.0, 1.0)
        speed = c.clearance_min_speed + (1.0 - c.clearance_min_speed) * ramp
        r, col = grids.to_cell(pose.x_m, pose.y_m)
        phi = np.ones(trav.shape)
        phi[r - rs.start, col - cs.start] = -1.0
        try:
            t = skfmm.travel_time(
                np.ma.MaskedArray(phi, mask=~trav), speed, dx=grids.config.resolution_m
            )
        except ValueError:
            return reach
        out = np.full(reach.shape, np.inf)
        out[rs, cs] = np.where(trav, np.ma.filled(t, np.inf), np.inf)
        out[r, col] = 0.0
        return out

    def plan(
        self, grids: OccupancyGrids, goal: np.ndarray, pose: Pose2D, reach: np.ndarray | None = None
    ) -> LocalPlan:
        """The next action toward the goal set (a boolean mask of the grid's shape).

        Uses the robot's reach field (computed here when not given): the path is traced back
        from the nearest goal cell down the field to the robot; the sub-goal is the path
        point subgoal_m along it."""
        if reach is None:
            reach = self.reach_field(grids, pose)
        cand = goal & np.isfinite(reach)
        if not cand.any():
            return LocalPlan(None, math.inf, False, None)
        idx = np.flatnonzero(cand.ravel())
        best = int(idx[np.argmin(reach.ravel()[idx])])
        gr, gc = divmod(best, grids.shape[1])
        dist = float(reach[gr, gc])
        if dist <= self.config.reached_m:
            return LocalPlan(None, dist, True, None)
        c = self.config
        path = descend(self.path_field(grids, pose, reach, dist), (gr, gc))
        # in sight: no cell of the line brings the body into an obstacle. The path hugs the
        # inflated obstacles (radius plus margin), so a line between two of its cells would
        # otherwise cross that boundary on rasterising alone
        free = np.isfinite(reach) | (grids.clearance_m() > c.radius_m)
        here = grids.to_cell(pose.x_m, pose.y_m)
        # the sub-goal: subgoal_m along the path, or the farthest path cell before that in
        # straight sight (heading for a point round a corner cuts the corner), but at least
        # subgoal_min_m along it
        sub = path[-1]
        for cell in reversed(path):
            if reach[cell] > c.subgoal_min_m and not line_free(free, here, cell):
                break
            sub = cell
            if reach[cell] >= c.subgoal_m:
                break
        sx, sy = grids.to_world(*sub)
        turn = turn_toward(pose, sx, sy, math.radians(c.turn_tolerance_deg))
        return LocalPlan(turn or Action.MOVE_FORWARD, dist, False, (sx, sy))
