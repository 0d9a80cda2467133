"""High-level planner: which waypoint to head for (RANGER's priority + dynamic blacklist).

Candidates are the mapped objects and the frontiers, in priority:
1. an object that matches the goal with confidence >= sigma_obj is the final goal;
2. a matching object below sigma_obj is a temporary waypoint, approached to look closer;
3. otherwise the reachable frontier with the best score, value - distance_weight * meters.
Every candidate must be reachable on the obstacle map. The blacklist holds targets that
stayed unreached for their step budget (`budget_steps` plus `budget_steps_per_m` per meter
of the path when chosen) and objects that failed verification: seen tau_obs
times without being detected, more often missed than detected.

The nearest-frontier ablation keeps rule 1 (go to a confident match) and replaces rules
2-3 by the nearest reachable frontier. The oracle-frontier bound keeps rules 1-2 and scores
frontiers by the true path to the goal through them (GoalDistance, the simulator's
geodesic): how much any value map could gain over nearest-frontier on an episode set.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from functools import cached_property
from typing import Protocol

import cv2
import numpy as np

from ranger.mapping.grids import Frontier, OccupancyGrids
from ranger.mapping.object_map import MappedObject


class TargetKind(StrEnum):
    FRONTIER = "frontier"
    OBJECT = "object"
    POINT = "point"


@dataclass(frozen=True)
class TargetKey:
    """What a target stands for, as the blacklist and the arrival state know it: a frontier
    by its 10-cell bin (row, col), an object by its id, a point (go_to) by nothing."""

    kind: TargetKind
    index: tuple[int, ...] = ()

    def __str__(self) -> str:
        return ":".join([self.kind.value, *(str(i) for i in self.index)])


def object_key(object_id: int) -> TargetKey:
    return TargetKey(TargetKind.OBJECT, (object_id,))


def frontier_key(cell: tuple[int, int]) -> TargetKey:
    """The key of the frontier whose target cell (row, col) this is (bins of 10 cells)."""
    return TargetKey(TargetKind.FRONTIER, (cell[0] // 10, cell[1] // 10))


class BanReason(StrEnum):
    """Why a target is on the blacklist."""

    VISITED = "visited"  # a frontier reached
    BLOCKED = "blocked"  # the robot kept bumping on the way
    UNREACHABLE = "unreachable"
    NO_PROGRESS = "no progress"
    OVER_BUDGET = "unreached within the step budget"
    FAILED_VERIFICATION = "failed verification"  # seen often, detected less often than not
    NOT_CONFIRMED = "not confirmed on arrival"


#: object bans that a second chance may lift (the way there was blocked, not the object)
_RETRIABLE = frozenset({BanReason.NO_PROGRESS, BanReason.OVER_BUDGET, BanReason.UNREACHABLE})
#: a frontier with a cell this close (meters) to the current exploration target's position
#: is that target (its cells drift as the map grows)
_SAME_FRONTIER_M = 1.0
#: meters the oracle counts for a frontier with no true way on to the goal (beyond any way
#: in a building, so such frontiers rank after every one that has a way)
_NO_WAY_M = 1e6


class Mode(StrEnum):
    EXPLORE = "explore"
    VERIFY = "verify"
    GOAL = "goal"
    NAVIGATE = "navigate"


class FrontierChoice(StrEnum):
    VALUE = "value"  # RANGER's value-guided choice
    NEAREST = "nearest"  # ablation
    ORACLE = "oracle"  # upper bound: the true distance to the goal (needs a GoalDistance)


class GoalDistance(Protocol):
    """Ground truth for the oracle-frontier bound (evaluation only, never on a robot)."""

    def distance_m(self, xy: tuple[float, float]) -> float:
        """Shortest walkable distance (meters) from a map point to the goal, inf if none."""
        ...


@dataclass(frozen=True)
class PlannerConfig:
    """Thresholds of the high-level planner.

    sigma_obj: confidence that makes a matching object the final goal; tau_obs: in-view
    observations before a candidate can be rejected as a false positive; match_margin /
    match_min: an object matches the goal when its similarity to the goal is within
    match_margin of the best vocabulary match and at least match_min; approach_m: stop
    distance from the object's points; approach_closer_m: the distance for an object whose
    arrival its foot did not confirm (see HierarchicalPlanner.approach_closer; None: none);
    foot_detour_m: the longest path (meters) to approach_m of the foot that such an
    arrival saw out of range (a longer one goes round what refused the step, through
    cells the map has only guessed, and the closer approach goes by the object's points);
    budget_steps (+ budget_steps_per_m per meter of path when it is chosen): steps before an
    unreached target is blacklisted (a goal 10 m away that a video showed needs more than
    one a room away); distance_weight: value lost per meter of travel; hysteresis: score
    margin a new frontier needs to replace the current one; frontier_visited_m: frontier
    cells this close to the robot are being explored already (a frontier being approached
    with no other cell in reach is reached, and banned with its neighbourhood);
    stall_steps: steps without getting 0.25 m closer before a target is given up;
    detour_m: a path that grows by more than this (meters) restarts that count from the
    new length; ban_radius_m: frontiers this close to a banned one are banned too;
    retry_near_m: an object given up for want of progress is
    tried again when it is detected within this path distance; own_margin_m: obstacles this
    close to an object's points are its own and do not hide it from an approach cell (a
    floor scan maps an object's foot apart from the points depth gave it);
    object_hysteresis_m: path meters another matching object must be nearer by to replace
    the object being approached (two fragments of one bed took turns as the goal until both
    failed verification); resume_steps: a target chosen again within this many steps of
    being left carries on with the steps, budget and progress it had (a one-step switch, or
    the retry with relaxed inflation when the robot is pressed against a wall, restarted its
    count every step, and a robot stuck behind a wall kept its goal for 150 steps)."""

    sigma_obj: float = 0.7
    tau_obs: int = 4
    match_margin: float = 0.1
    match_min: float = 0.45
    approach_m: float = 0.8
    approach_closer_m: float | None = None
    foot_detour_m: float = 1.5
    budget_steps: int = 80
    budget_steps_per_m: float = 6.0
    retry_near_m: float = 1.5
    distance_weight: float = 0.04
    hysteresis: float = 0.25
    frontier_choice: FrontierChoice = FrontierChoice.VALUE
    frontier_visited_m: float = 0.3
    stall_steps: int = 25
    detour_m: float = 1.0
    ban_radius_m: float = 0.6
    own_margin_m: float = 0.1
    object_hysteresis_m: float = 1.0
    resume_steps: int = 10


@dataclass(frozen=True, eq=False)
class Target:
    """Where to go: a goal cell set on the grid and what it stands for; xy: the point it is
    about (world x, y in meters: an object's centre, a frontier's target cell)."""

    mode: Mode
    key: TargetKey
    goal_mask: np.ndarray
    xy: tuple[float, float]
    object_id: int | None = None
    value: float = 0.0
    description: str = ""


@dataclass
class PlanContext:
    """What the planner sees at one step."""

    grids: OccupancyGrids
    objects: list[MappedObject]
    goal_embedding: np.ndarray
    best_vocabulary_similarity: float
    values: np.ndarray
    reach: np.ndarray  # travel distance (m) from the robot to every cell, inf if unreachable
    step: int

    @cached_property
    def reachable(self) -> np.ndarray:
        """Cells the robot can reach (computed once per step, not per candidate object)."""
        return np.isfinite(self.reach)


def approach_mask(
    grids: OccupancyGrids,
    points: np.ndarray,
    approach_m: float,
    standable: np.ndarray | None = None,
    own_margin_m: float = 0.1,
) -> np.ndarray:
    """Cells within approach_m (2D) of an object's points, from which a straight line of
    free cells reaches it (obstacle cells within own_margin_m of its points are its own);
    with standable (cells the robot can stand on, e.g. reachable ones), only those count.
    When no such cell sees it (a map still thin there), all cells within approach_m do."""
    rows, cols, ok = grids.cells_of(points)
    m = np.zeros(grids.shape, dtype=np.uint8)
    m[rows[ok], cols[ok]] = 1
    if not m.any():
        return m.astype(bool)
    pad = math.ceil(approach_m / grids.config.resolution_m) + 1
    r0, r1 = max(int(rows[ok].min()) - pad, 0), min(int(rows[ok].max()) + pad + 1, grids.shape[0])
    c0, c1 = max(int(cols[ok].min()) - pad, 0), min(int(cols[ok].max()) + pad + 1, grids.shape[1])
    sub = 1 - m[r0:r1, c0:c1]
    d = cv2.distanceTransform(sub.astype(np.uint8), cv2.DIST_L2, 5) * grids.config.resolution_m
    near = (d <= approach_m) & (sub > 0)
    # the object's own cells (and those round them) do not hide it
    k = max(1, round(own_margin_m / grids.config.resolution_m))
    own = cv2.dilate(m[r0:r1, c0:c1], np.ones((2 * k + 1, 2 * k + 1), np.uint8)) > 0
    stand = near if standable is None else near & standable[r0:r1, c0:c1]
    sight = in_sight(grids.obstacle[r0:r1, c0:c1] & ~own, stand, np.argwhere(m[r0:r1, c0:c1]))
    out = np.zeros(grids.shape, dtype=bool)
    # standing behind a wall 0.8 m from it neither verifies nor reaches it; only when no
    # cell in reach of it sees it (a map still thin there) do all cells in reach count
    out[r0:r1, c0:c1] = sight if sight.any() else near
    return out


def in_sight(obstacle: np.ndarray, cells: np.ndarray, target_cells: np.ndarray) -> np.ndarray:
    """The cells of the mask `cells` with a straight line of free (not obstacle) cells to the
    centre of target_cells ((row, col) rows); the lines are sampled every half cell."""
    rows, cols = np.nonzero(cells)
    out = np.zeros(cells.shape, dtype=bool)
    if len(rows) == 0 or len(target_cells) == 0:
        return out
    tr, tc = target_cells.mean(axis=0)
    n = int(2 * max(np.abs(rows - tr).max(), np.abs(cols - tc).max())) + 2
    t = np.linspace(0.0, 1.0, n)[None, :]
    rr = np.rint(rows[:, None] + t * (tr - rows[:, None])).astype(int)
    cc = np.rint(cols[:, None] + t * (tc - cols[:, None])).astype(int)
    h, w = obstacle.shape
    inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    hit = np.zeros(rr.shape, dtype=bool)
    hit[inside] = obstacle[rr[inside], cc[inside]]
    out[rows, cols] = ~hit.any(axis=1)
    return out


def object_target(
    grids: OccupancyGrids,
    o: MappedObject,
    mode: Mode,
    approach_m: float,
    standable: np.ndarray | None = None,
    own_margin_m: float = 0.1,
) -> Target:
    """Approach an object: the cells within approach_m of its points that see it (see
    approach_mask), facing its centre."""
    c = o.center
    return Target(
        mode,
        object_key(o.id),
        approach_mask(grids, o.points, approach_m, standable, own_margin_m),
        (float(c[0]), float(c[1])),
        o.id,
        float(o.confidence),
        f"{o.label} #{o.id}",
    )


def disk_mask(grids: OccupancyGrids, xy: tuple[float, float], radius_m: float) -> np.ndarray:
    m = np.zeros(grids.shape, dtype=np.uint8)
    r, c = grids.to_cell(*xy)
    cv2.circle(m, (c, r), max(1, int(radius_m / grids.config.resolution_m)), 1, -1)
    return m.astype(bool)


def frontier_value(
    values: np.ndarray, cell: tuple[int, int], prior: float, radii: tuple[int, ...] = (10, 20, 40)
) -> float:
    """Best value near a frontier cell: within the first radius (cells) that holds any valued
    cell, else the prior. Frontiers border unseen space, and one revealed by a glimpse may
    have no valued cell close by; counting that as 0 (values are ~0.3-0.5) sent the robot
    away from the frontiers it had just discovered."""
    r, c = cell
    for k in radii:
        win = values[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1]
        ok = np.isfinite(win)
        if ok.any():
            return float(win[ok].max())
    return prior


def _distance_m(grids: OccupancyGrids, cells: np.ndarray, xy: tuple[float, float]) -> float:
    """Distance (meters, straight line) from a point to the nearest of some cells."""
    return float(np.min(np.linalg.norm(grids.cells_to_world(cells) - np.asarray(xy), axis=1)))


@dataclass
class _Pursuit:
    """Progress toward one target: steps it has been the target, its step budget, the best
    path distance to it (meters), the step count of the latest progress, and the navigator
    step it was last counted at (a step counts once, however often select runs in it)."""

    budget: float
    steps: int = 0
    best_distance_m: float = math.inf
    last_progress: int = 0
    counted_at: int = 0


@dataclass
class HierarchicalPlanner:
    """Stateful per episode (current target, blacklist). goal_distance: the ground truth
    that FrontierChoice.ORACLE scores frontiers by (required for it, unused otherwise)."""

    config: PlannerConfig = field(default_factory=PlannerConfig)
    goal_distance: GoalDistance | None = None
    blacklist: dict[TargetKey, BanReason] = field(default_factory=dict)
    _current: Target | None = None
    # the current target's progress, and that of targets left within resume_steps
    _pursuits: dict[TargetKey, _Pursuit] = field(default_factory=dict)
    _banned_xy: list[tuple[float, float]] = field(default_factory=list)
    # objects to approach closer, each with the floor contact its arrival saw out of range
    _closer: dict[int, tuple[float, float] | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.config.frontier_choice == FrontierChoice.ORACLE and self.goal_distance is None:
            raise ValueError(
                "the oracle-frontier planner scores frontiers by the true distance to the "
                "goal: pass goal_distance (only an evaluation on the simulator has one)"
            )

    def __deepcopy__(self, memo: dict[int, object]) -> HierarchicalPlanner:
        # a dry run copies the planner's memory; the truth is read-only and shared (a
        # simulator's world, with its ray-casting scene, cannot be copied)
        if self.goal_distance is not None:
            memo[id(self.goal_distance)] = self.goal_distance
        new = copy.copy(self)
        memo[id(self)] = new
        for k, v in vars(self).items():
            setattr(new, k, copy.deepcopy(v, memo))
        return new

    def reset(self) -> None:
        self.blacklist.clear()
        self._banned_xy.clear()
        self._closer.clear()
        self._current = None
        self._pursuits.clear()

    def matches(self, o: MappedObject, ctx: PlanContext) -> bool:
        s = float(o.feature @ ctx.goal_embedding)
        c = self.config
        return s >= max(ctx.best_vocabulary_similarity - c.match_margin, c.match_min)

    def is_false_positive(self, o: MappedObject) -> bool:
        c = self.config
        return o.n_in_view >= c.tau_obs and o.n_missed > o.n_detections

    def forgive_frontiers(self) -> bool:
        """Lift the bans on frontiers (blocked, no progress, unreachable) and on objects
        given up for want of progress (not those that failed verification) once the map has
        changed enough that they may be worth another try; True if any was lifted."""
        keys = [
            k
            for k, why in self.blacklist.items()
            if k.kind is TargetKind.FRONTIER or (k.kind is TargetKind.OBJECT and why in _RETRIABLE)
        ]
        for k in keys:
            del self.blacklist[k]
        had = bool(keys or self._banned_xy)
        self._banned_xy.clear()
        return had

    def ban(self, key: TargetKey, reason: BanReason) -> None:
        self.blacklist[key] = reason
        if self._current is not None and self._current.key == key:
            if self._current.mode == Mode.EXPLORE:
                self._banned_xy.append(self._current.xy)  # the whole neighbourhood, not one cell
            self._current = None

    def not_pursued(self) -> None:
        """The step just counted was not spent going to the current target (the look round
        of a fresh map): it counts toward neither its budget nor its stall. A door beside
        the start was given up for want of progress during the look round, and the robot
        never went through it (seed-6-0-002, `rgb`)."""
        p = self._pursuits.get(self._current.key) if self._current is not None else None
        if p is not None and p.steps > 0:
            p.steps -= 1
            p.last_progress = min(p.last_progress, p.steps)

    def approach_closer(self, object_id: int, foot_xy: tuple[float, float] | None = None) -> bool:
        """From now on approach this object to approach_closer_m: the robot arrived by the
        map, and the object's foot did not confirm that it is in range (not seen, or the
        step toward it refused). foot_xy (world, m): the foot that arrival saw out of
        range; the closer approach goes to within approach_m of it where the path there
        is short (see target_for; depth that bled in front of the object put its points
        round the robot, and something in between refused the step), else to
        approach_closer_m of the object's points. False when there is no closer distance
        or it is in use."""
        if self.config.approach_closer_m is None or object_id in self._closer:
            return False
        self._closer[object_id] = foot_xy
        return True

    def approach_distance_m(self, object_id: int) -> float:
        """How near to approach an object's points (m): approach_closer_m once its arrival
        went unconfirmed (approach_closer), else approach_m."""
        c = self.config
        if c.approach_closer_m is not None and object_id in self._closer:
            return c.approach_closer_m
        return c.approach_m

    def target_for(
        self,
        grids: OccupancyGrids,
        o: MappedObject,
        mode: Mode,
        standable: np.ndarray,
        reach: np.ndarray | None = None,
    ) -> Target:
        """The target for approaching an object (see object_target), at
        approach_distance_m of its points: for find()'s choices and go_to's alike. Once an
        arrival saw the object's foot out of range (approach_closer), the cells within
        approach_m of that foot that reach (the robot's reach field, meters) puts within
        foot_detour_m are the target instead, where there are any."""
        approach = self.approach_distance_m(o.id)
        t = object_target(grids, o, mode, approach, standable, self.config.own_margin_m)
        foot = self._closer.get(o.id)
        if foot is not None and reach is not None:
            at_foot = approach_mask(
                grids,
                np.array([[foot[0], foot[1], 0.0]]),
                self.config.approach_m,
                standable,
                self.config.own_margin_m,
            )
            at_foot &= standable & (reach <= self.config.foot_detour_m)
            if at_foot.any():
                t = replace(t, goal_mask=at_foot)
        return t

    def foot_of(self, object_id: int) -> tuple[float, float] | None:
        """The foot (world x, y, meters) an unconfirmed arrival at this object saw out of
        range, if any (see approach_closer)."""
        return self._closer.get(object_id)

    def _object_target(self, o: MappedObject, mode: Mode, ctx: PlanContext) -> Target | None:
        t = self.target_for(ctx.grids, o, mode, ctx.reachable, ctx.reach)
        d = ctx.reach[t.goal_mask]
        if d.size == 0 or not np.isfinite(d).any():
            return None
        return t

    def select(self, ctx: PlanContext) -> Target | None:
        """The waypoint for this step, or None when nothing reachable is left."""
        c = self.config
        p = self._pursuits.get(self._current.key) if self._current is not None else None
        if self._current is not None and p is not None and ctx.step != p.counted_at:
            p.steps += 1
            p.counted_at = ctx.step
            if p.steps > p.budget:
                self.ban(self._current.key, BanReason.OVER_BUDGET)
            elif p.steps - p.last_progress > c.stall_steps:
                self.ban(self._current.key, BanReason.NO_PROGRESS)
        for o in ctx.objects:
            key = object_key(o.id)
            if not self.matches(o, ctx):
                continue
            fp = self.is_false_positive(o)
            if key not in self.blacklist and fp:
                self.ban(key, BanReason.FAILED_VERIFICATION)
            elif not fp and self.blacklist.get(key) == BanReason.FAILED_VERIFICATION:
                # the detector missed it for a while (far, cut off, occluded) and has since
                # seen it more often than not: the evidence reversed, so does the ban
                del self.blacklist[key]
            elif self.blacklist.get(key) in _RETRIABLE and o.last_step == ctx.step:
                # given up for the way there, and now detected close by (the robot came
                # another way): worth going to after all
                t = self._object_target(o, Mode.GOAL, ctx)
                if t is not None and float(ctx.reach[t.goal_mask].min()) <= c.retry_near_m:
                    del self.blacklist[key]
        candidates = [
            o
            for o in ctx.objects
            if object_key(o.id) not in self.blacklist and self.matches(o, ctx)
        ]
        confident = [o for o in candidates if o.confidence >= c.sigma_obj]
        pick = self._nearest_object(confident, Mode.GOAL, ctx)
        if pick is None and c.frontier_choice != FrontierChoice.NEAREST:
            pick = self._nearest_object(
                [o for o in candidates if o.confidence < c.sigma_obj], Mode.VERIFY, ctx
            )
        if pick is None:
            pick = self._frontier(ctx)
        self._pursuits = {
            k: q
            for k, q in self._pursuits.items()
            if ctx.step - q.counted_at <= c.resume_steps and k not in self.blacklist
        }
        if pick is not None:
            way = ctx.reach[pick.goal_mask]
            d = float(way.min()) if way.size else math.inf
            p = self._pursuits.get(pick.key)
            if p is None:
                budget = c.budget_steps + c.budget_steps_per_m * (d if math.isfinite(d) else 0.0)
                p = self._pursuits[pick.key] = _Pursuit(budget, counted_at=ctx.step)
            # measured on the reach field it was chosen on (the retry with relaxed
            # inflation's, when the robot is pressed against a wall and the full one
            # reaches nothing); nearer, or the map showed the way to be longer (a wall
            # where none was mapped, a doorway marked blocked): progress counts from here
            if d < p.best_distance_m - 0.25 or (
                math.isfinite(d) and d > p.best_distance_m + c.detour_m
            ):
                p.best_distance_m, p.last_progress = d, p.steps
        self._current = pick
        return pick

    def _nearest_object(
        self, objs: list[MappedObject], mode: Mode, ctx: PlanContext
    ) -> Target | None:
        best, best_d = None, math.inf
        cur = self._current
        for o in objs:
            t = self._object_target(o, mode, ctx)
            if t is None:
                continue
            d = float(ctx.reach[t.goal_mask].min())
            if cur is not None and cur.mode == mode and cur.object_id == o.id:
                d -= self.config.object_hysteresis_m
            if d < best_d:
                best, best_d = t, d
        return best

    def _goal_distance(self, xy: tuple[float, float]) -> float:
        assert self.goal_distance is not None  # checked at construction
        d = self.goal_distance.distance_m(xy)
        # a frontier the truth has no way on from (seen through a window, or misplaced by
        # the map) ranks after every one that has, but stays a candidate
        return d if math.isfinite(d) else _NO_WAY_M

    def _near_ban(self, xy: tuple[float, float], bans: list[tuple[float, float]]) -> bool:
        """Whether xy lies within ban_radius_m of one of the banned positions."""
        return any(math.dist(xy, b) < self.config.ban_radius_m for b in bans)

    def _frontier(self, ctx: PlanContext, use_prior: bool = True) -> Target | None:
        c = self.config
        scored: list[tuple[float, Frontier, TargetKey]] = []
        vals = ctx.values
        finite = vals[np.isfinite(vals)]
        prior = float(np.median(finite)) if finite.size else 0.0
        cur = self._current
        arrived: list[tuple[float, float]] = []
        for f in ctx.grids.frontiers(use_prior):
            key = frontier_key(f.target_cell)
            if key in self.blacklist or self._near_ban(f.target_xy, self._banned_xy):
                continue
            # only the frontier cells the robot can stand on count; one at its feet is visited
            reach = ctx.reach[f.cells[:, 0], f.cells[:, 1]]
            reachable = np.isfinite(reach)
            ok = reachable & (reach >= c.frontier_visited_m)
            if not ok.any():
                if (
                    reachable.any()
                    and cur is not None
                    and cur.mode == Mode.EXPLORE
                    and _distance_m(ctx.grids, f.cells, cur.xy) < _SAME_FRONTIER_M
                ):
                    arrived.append(f.target_xy)
                continue
            d = float(reach[ok].min())
            cells = f.cells[ok]
            target = tuple(
                int(v) for v in cells[int(np.argmin(np.abs(reach[ok] - np.median(reach[ok]))))]
            )
            f = Frontier(cells, target, ctx.grids.to_world(*target))  # type: ignore[arg-type]
            if c.frontier_choice == FrontierChoice.NEAREST:
                score = -d
            elif c.frontier_choice == FrontierChoice.ORACLE:
                score = -(d + self._goal_distance(f.target_xy))
            else:
                score = frontier_value(vals, f.target_cell, prior) - c.distance_weight * d
            scored.append((score, f, key))
        if arrived:
            # the frontier being approached is reached: every cell of it the robot can reach
            # lies within frontier_visited_m. It is visited, and so is its neighbourhood:
            # left out only while that near, it came back as the best one step away, and the
            # robot turned round to it and back for dozens of steps (a patch of floor beside
            # it that a camera seeing the floor from a meter on never clears)
            self._banned_xy.extend(arrived)
            scored = [s for s in scored if not self._near_ban(s[1].target_xy, arrived)]
        if not scored and use_prior and ctx.grids.has_prior:
            # nothing new beyond what a video showed: look again where only the video looked
            # (the target may have been missed there, or moved)
            return self._frontier(ctx, use_prior=False)
        if not scored:
            return None
        scored.sort(key=lambda s: -s[0])
        score, f, key = scored[0]
        if cur is not None and cur.mode == Mode.EXPLORE and key != cur.key:
            # stay with the frontier being approached (its cells drift as the map grows)
            # unless another one is clearly better: oscillating between far-apart frontiers
            # wastes the step budget
            for s2, f2, _k2 in scored:
                same = _distance_m(ctx.grids, f2.cells, cur.xy) < _SAME_FRONTIER_M
                if same and s2 >= score - c.hysteresis:
                    score, f, key = s2, f2, cur.key
                    break
        mask = np.zeros(ctx.grids.shape, dtype=bool)
        mask[f.cells[:, 0], f.cells[:, 1]] = True
        return Target(
            Mode.EXPLORE,
            key,
            mask,
            f.target_xy,
            None,
            score,
            f"frontier at ({f.target_xy[0]:.1f}, {f.target_xy[1]:.1f})",
        )
