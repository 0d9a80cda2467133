"""Frontiers, value map, FMM action choice and the blacklist on hand-made grids."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
import pytest

from ranger.camera import CameraIntrinsics, T_world_cam_from_agent
from ranger.envs.base import Action
from ranger.geometry.base import GeometryEstimate, PointMap
from ranger.mapping.grids import DEPTH_IGNORED, GridConfig, OccupancyGrids
from ranger.mapping.object_map import MappedObject
from ranger.mapping.value_map import ValueMap
from ranger.memory.keyframes import Keyframe, KeyframeMemory, MemoryConfig, point_strips
from ranger.perception.base import strip_edges
from ranger.planning.fmm import FMMPlanner, LocalPlannerConfig, Pose2D, descend, line_free
from ranger.planning.high_level import (
    BanReason,
    FrontierChoice,
    HierarchicalPlanner,
    Mode,
    PlanContext,
    PlannerConfig,
    Target,
    approach_mask,
    disk_mask,
    frontier_value,
    object_key,
)
from ranger.presets import get_preset


def _grids(size_m: float = 6.0) -> OccupancyGrids:
    return OccupancyGrids(GridConfig(resolution_m=0.05, size_m=size_m), (0.0, 0.0))


def _room(g: OccupancyGrids, half: float = 1.5, door: bool = False) -> None:
    """Explored square room [-half, half]^2 with walls; optional gap (door) in the east wall."""
    n = g.shape[0]
    lo, hi = g.to_cell(-half, -half), g.to_cell(half, half)
    g.explored[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1] = True
    g.obstacle_hits[lo[0], lo[1] : hi[1] + 1] = 5
    g.obstacle_hits[hi[0], lo[1] : hi[1] + 1] = 5
    g.obstacle_hits[lo[0] : hi[0] + 1, lo[1]] = 5
    g.obstacle_hits[lo[0] : hi[0] + 1, hi[1]] = 5
    if door:
        mid = (lo[0] + hi[0]) // 2
        g.obstacle_hits[mid - 10 : mid + 10, hi[1]] = 0
    g._grow(0, 0, n - 1, n - 1)


def test_frontier_only_at_the_door() -> None:
    g = _grids()
    _room(g)
    assert g.frontiers() == []
    _room(g, door=True)
    fr = g.frontiers()
    assert len(fr) == 1
    x, y = fr[0].target_xy
    assert abs(x - 1.5) < 0.1 and abs(y) < 0.3


def _object(points: np.ndarray, feat: np.ndarray, conf: float, oid: int = 0) -> MappedObject:
    return MappedObject(oid, points, feat, conf, Counter({"thing": 1}), n_detections=1)


def test_value_map_projects_keyframes_and_objects() -> None:
    g = _grids()
    goal = np.array([1.0, 0.0], dtype=np.float32)
    vm = ValueMap(g, goal)
    pts = np.array([[0.5, 0.5, 0.0], [0.55, 0.5, 0.0]], dtype=np.float32)
    kf = Keyframe(
        0, 0, np.zeros((6, 8, 3), np.uint8), np.eye(4), pts, np.array([0.6, 0.8], np.float32), ()
    )
    vm.add_keyframes([kf, kf])
    v = vm.values([])
    r, c = g.to_cell(0.5, 0.5)
    assert math.isclose(float(v[r, c]), 0.6, rel_tol=1e-6)
    assert np.isnan(v[g.to_cell(-1.0, -1.0)])
    obj = _object(np.array([[0.5, 0.5, 0.3]]), np.array([1.0, 0.0], np.float32), 0.9)
    v = vm.values([obj])
    assert math.isclose(float(v[r, c]), 1.0)  # V = max(s_obj, s_img)
    weak = _object(np.array([[0.5, 0.5, 0.3]]), np.array([0.0, 1.0], np.float32), 0.9)
    assert math.isclose(float(vm.values([weak])[r, c]), 0.6, rel_tol=1e-6)


def test_value_map_projects_each_strip_through_its_own_points() -> None:
    """A keyframe with strip embeddings: each point takes its strip's similarity (a doorway
    on one side of the view gets what is seen through it); the max over keyframes holds
    per cell, also for several points in one cell."""
    g = _grids()
    goal = np.array([1.0, 0.0], dtype=np.float32)
    vm = ValueMap(g, goal)
    pts = np.array([[0.5, 0.5, 0.0], [0.52, 0.5, 0.0], [-0.5, 0.5, 0.0]], dtype=np.float32)
    strips = np.array([[0.9, np.sqrt(1 - 0.81)], [0.2, np.sqrt(1 - 0.04)]], np.float32)
    kf = Keyframe(
        0,
        0,
        np.zeros((6, 8, 3), np.uint8),
        np.eye(4),
        pts,
        np.array([0.6, 0.8], np.float32),
        (),
        strip_embeddings=strips,
        point_strips=np.array([1, 0, 1], np.int8),  # the first two share a cell
    )
    vm.add_keyframes([kf])
    v = vm.values([])
    assert math.isclose(float(v[g.to_cell(0.5, 0.5)]), 0.9, rel_tol=1e-6)
    assert math.isclose(float(v[g.to_cell(-0.5, 0.5)]), 0.2, rel_tol=1e-6)
    whole = Keyframe(1, 1, kf.thumbnail, np.eye(4), pts, np.array([0.6, 0.8], np.float32), ())
    vm.add_keyframes([whole])
    v = vm.values([])
    assert math.isclose(float(v[g.to_cell(-0.5, 0.5)]), 0.6, rel_tol=1e-6)
    assert math.isclose(float(v[g.to_cell(0.5, 0.5)]), 0.9, rel_tol=1e-6)
    with pytest.raises(ValueError, match="value_strips"):
        KeyframeMemory(MemoryConfig(value_strips=0))


def test_point_strips_follow_the_image_columns() -> None:
    """A camera at (1, 2) looking along +y: a point ahead is in the middle strip, one to
    its left (-x) in the first, one to its right in the last; off the side clips."""
    intr = CameraIntrinsics.from_hfov(640, 480, 90.0)
    T = T_world_cam_from_agent(1.0, 2.0, math.pi / 2, 0.0, 0.88)
    pts = np.array(
        [[1.0, 5.0, 0.88], [0.0, 4.0, 0.88], [2.0, 4.0, 0.5], [-9.0, 3.0, 0.88]], np.float32
    )
    assert point_strips(pts, T, intr, 3).tolist() == [1, 0, 2, 0]
    assert point_strips(pts, T, intr, 1).tolist() == [0, 0, 0, 0]
    # the strips are the embedders' (strip_edges): 640 / 3 px puts column 213 in the
    # second strip, 212 in the first
    edges = strip_edges(640, 3)
    assert edges == [0, 213, 427, 640]
    near = np.array(
        [[1.0 + (u - intr.cx) * 2.0 / intr.fx, 4.0, 0.88] for u in (212.8, 213.2)], np.float32
    )
    assert point_strips(near, T, intr, 3).tolist() == [0, 1]


def test_fmm_action_choice() -> None:
    g = _grids()
    _room(g)
    fmm = FMMPlanner()
    goal = disk_mask(g, (1.0, 0.0), 0.1)
    assert fmm.plan(g, goal, Pose2D(0.0, 0.0, 0.0)).action == Action.MOVE_FORWARD
    assert fmm.plan(g, goal, Pose2D(0.0, 0.0, math.pi / 2)).action == Action.TURN_RIGHT
    assert fmm.plan(g, goal, Pose2D(0.0, 0.0, -math.pi / 2)).action == Action.TURN_LEFT
    reached = fmm.plan(g, goal, Pose2D(1.0, 0.0, 0.0))
    assert reached.reached and reached.action is None
    # a wall between robot and goal: the path goes round it, the distance grows
    straight = fmm.plan(g, goal, Pose2D(-1.0, 0.0, 0.0)).distance_m
    r0, c = g.to_cell(-0.5, 0.0)
    g.obstacle_hits[r0 - 12 : r0 + 12, c] = 5
    g.version += 1
    around = fmm.plan(g, goal, Pose2D(-1.0, 0.0, 0.0))
    assert around.distance_m > straight + 0.3
    assert around.subgoal_xy is not None and abs(around.subgoal_xy[1]) > 0.1
    # outside the room: unreachable
    far = disk_mask(g, (2.5, 2.5), 0.1)
    assert fmm.plan(g, far, Pose2D(0.0, 0.0, 0.0)).action is None


def _ctx(g: OccupancyGrids, objs: list[MappedObject], step: int = 0) -> PlanContext:
    pose = Pose2D(0.0, 0.0, 0.0)
    reach = FMMPlanner().reach_field(g, pose)
    return PlanContext(
        g,
        objs,
        np.array([1.0, 0.0], np.float32),
        1.0,
        np.full(g.shape, np.nan, np.float32),
        reach,
        step,
    )


def test_priority_and_blacklist() -> None:
    g = _grids()
    _room(g, door=True)
    pts = np.array([[1.0, 1.0, 0.4], [1.05, 1.0, 0.4]])
    goal_feat = np.array([1.0, 0.0], np.float32)
    planner = HierarchicalPlanner(PlannerConfig(sigma_obj=0.7, tau_obs=3, budget_steps=5))
    # nothing matches -> frontier (the door)
    t = planner.select(_ctx(g, [_object(pts, np.array([0.0, 1.0], np.float32), 0.9)]))
    assert t is not None and t.mode == Mode.EXPLORE
    # a low-confidence match is a waypoint to verify, a confident one the goal
    weak = _object(pts, goal_feat, 0.5)
    t = planner.select(_ctx(g, [weak]))
    assert t is not None and t.mode == Mode.VERIFY and t.object_id == 0
    strong = _object(pts, goal_feat, 0.9, oid=1)
    t = planner.select(_ctx(g, [weak, strong]))
    assert t is not None and t.mode == Mode.GOAL and t.object_id == 1
    # seen tau_obs times, mostly missed -> false positive, blacklisted
    strong.n_in_view, strong.n_missed = 3, 3
    t = planner.select(_ctx(g, [strong]))
    assert object_key(1) in planner.blacklist and (t is None or t.object_id != 1)
    # regression: a ban from early misses (far, cut off) stayed after the object had been
    # detected dozens of times; the ban follows the evidence
    strong.n_detections, strong.n_in_view = 10, 8
    t = planner.select(_ctx(g, [strong]))
    assert object_key(1) not in planner.blacklist
    assert t is not None and t.mode == Mode.GOAL and t.object_id == 1
    # a target that stays unreached past the budget is blacklisted
    # (counted in navigator steps: select runs more than once in some steps)
    planner = HierarchicalPlanner(PlannerConfig(budget_steps=5, budget_steps_per_m=0.0))
    first = planner.select(_ctx(g, []))
    assert first is not None
    for step in range(1, 6):
        planner.select(_ctx(g, [], step))
        planner.select(_ctx(g, [], step))
    assert first.key not in planner.blacklist
    planner.select(_ctx(g, [], 6))
    assert planner.blacklist.get(first.key) == BanReason.OVER_BUDGET
    # the budget grows with the path when chosen (a far goal a video showed needs longer)
    planner = HierarchicalPlanner(PlannerConfig(budget_steps=5, budget_steps_per_m=6.0))
    ctx = _ctx(g, [])
    first = planner.select(ctx)
    assert first is not None
    d0 = float(ctx.reach[first.goal_mask].min())
    assert d0 > 1.0
    for step in range(1, 7):
        planner.select(_ctx(g, [], step))
    assert first.key not in planner.blacklist
    for step in range(7, 7 + int(6.0 * d0)):
        planner.select(_ctx(g, [], step))
    assert planner.blacklist.get(first.key) == BanReason.OVER_BUDGET


def test_progress_counts_on_the_relaxed_reach_field() -> None:
    """Found tracing seed-3-ctx0-001 (`rgb`): pressed against a wall, the full inflation
    reaches nothing and the target is chosen again on the relaxed reach field, but the
    way was measured on the full field, where it stayed infinite for 25 steps, so no step
    could count as progress. Progress is measured on the field the target is chosen on.
    (In that run the way, measured, did not shrink either: the frontier is still given
    up there, rightly.)"""
    g = _grids()
    _room(g, door=True)
    planner = HierarchicalPlanner(PlannerConfig(stall_steps=5))
    base = _ctx(g, [], 0)
    walled = replace(base, reach=np.full(g.shape, np.inf, np.float32))
    first = planner.select(base)
    assert first is not None
    for step in range(1, 20):  # squeezed: only the relaxed field reaches it, nearer each step
        assert planner.select(replace(walled, step=step)) is None
        relaxed = replace(base, reach=base.reach + np.float32(2.0 - 0.1 * step), step=step)
        assert planner.select(relaxed).key == first.key  # type: ignore[union-attr]
    assert first.key not in planner.blacklist
    for step in range(20, 28):  # and then no nearer: given up
        planner.select(replace(walled, step=step))
        planner.select(replace(base, reach=base.reach + np.float32(0.1), step=step))
    assert planner.blacklist.get(first.key) == BanReason.NO_PROGRESS


def test_look_round_steps_do_not_count_against_a_target() -> None:
    """Regression (seed-6-0-002, `rgb`): the door beside the start was the target during
    the look round of a fresh map, which turns in place for two dozen steps; it was given
    up for want of progress, and the robot never went through it. Steps the navigator
    marks not_pursued count toward neither the stall nor the budget."""
    g = _grids()
    _room(g, door=True)
    planner = HierarchicalPlanner(PlannerConfig(stall_steps=5, budget_steps=8))
    first = planner.select(_ctx(g, [], 0))
    assert first is not None
    for step in range(1, 30):  # looking round: no progress, nothing counted
        assert planner.select(_ctx(g, [], step)).key == first.key  # type: ignore[union-attr]
        planner.not_pursued()
    assert first.key not in planner.blacklist
    for step in range(30, 37):  # pursued, and no nearer: given up
        planner.select(_ctx(g, [], step))
    assert planner.blacklist.get(first.key) == BanReason.NO_PROGRESS


def test_a_target_chosen_again_keeps_its_count() -> None:
    """Regression (seed-7-ctx0-001, `rgb` with a video): pressed against a wall, the robot
    found nothing reachable with the full inflation, and the retry with relaxed inflation
    chose its goal anew in the same step, which restarted the goal's step count and budget
    every step; it kept a toilet behind the wall as its goal for 150 steps. A target chosen
    again within resume_steps carries on with its count; one left for longer starts afresh."""
    g = _grids()
    _room(g, door=True)
    planner = HierarchicalPlanner(PlannerConfig(budget_steps=5, budget_steps_per_m=0.0))
    first = planner.select(_ctx(g, [], 0))
    assert first is not None
    walled = replace(_ctx(g, []), reach=np.full(g.shape, np.inf, np.float32))
    for step in range(1, 6):
        assert planner.select(replace(walled, step=step)) is None  # nothing reachable
        assert planner.select(_ctx(g, [], step)).key == first.key  # type: ignore[union-attr]
    assert first.key not in planner.blacklist
    planner.select(_ctx(g, [], 6))
    assert planner.blacklist.get(first.key) == BanReason.OVER_BUDGET
    # left for longer than resume_steps: a fresh count
    planner = HierarchicalPlanner(
        PlannerConfig(budget_steps=5, budget_steps_per_m=0.0, resume_steps=2)
    )
    first = planner.select(_ctx(g, [], 0))
    for step in range(1, 4):
        planner.select(_ctx(g, [], step))
    assert planner.select(replace(walled, step=4)) is None
    planner.select(replace(walled, step=7))
    for step in range(8, 13):
        assert planner.select(_ctx(g, [], step)).key == first.key  # type: ignore[union-attr]
    assert first.key not in planner.blacklist


def test_forgiving_frontiers_keeps_object_bans() -> None:
    """Frontiers banned for bumps or no progress, and objects given up for want of progress,
    get a second chance when nothing else is left; false-positive objects stay banned."""
    g = _grids()
    _room(g, door=True)
    planner = HierarchicalPlanner(PlannerConfig())
    first = planner.select(_ctx(g, []))
    assert first is not None and first.mode == Mode.EXPLORE
    planner.ban(first.key, BanReason.BLOCKED)
    planner.ban(object_key(3), BanReason.FAILED_VERIFICATION)
    planner.ban(object_key(4), BanReason.NO_PROGRESS)  # regression: a goal given up at a doorway
    assert planner.select(_ctx(g, [])) is None  # the only frontier is banned
    assert planner.forgive_frontiers()
    again = planner.select(_ctx(g, []))
    assert again is not None and again.key == first.key
    # the object whose way was blocked gets a second chance, the false positive does not
    assert planner.blacklist == {object_key(3): BanReason.FAILED_VERIFICATION}
    assert not HierarchicalPlanner(PlannerConfig()).forgive_frontiers()


def test_keyframe_memory_is_bounded() -> None:
    mem = KeyframeMemory(MemoryConfig(max_keyframes=5))
    for i in range(20):
        T = np.eye(4)
        T[0, 3] = 0.01 * i if i < 10 else float(i)  # ten near-duplicates, then spread out
        mem.add(
            Keyframe(
                i,
                i,
                np.zeros((2, 2, 3), np.uint8),
                T,
                np.zeros((0, 3), np.float32),
                np.zeros(2, np.float32),
                (),
            )
        )
        assert len(mem) <= 5
    kept = [k.index for k in mem]
    assert 19 in kept and mem.dropped == 15
    assert sum(1 for i in kept if i < 10) <= 1  # redundant ones went first


def test_footprint_at_the_map_edge() -> None:
    # regression: windows near the upper map edges were not clipped and broke broadcasting
    g = _grids(size_m=2.0)
    x, y = g.to_world(g.shape[0] - 1, g.shape[1] - 1)
    g.mark_footprint(x, y, 0.18)
    assert g.known_free[-1, -1]
    trav = FMMPlanner().traversible(g, Pose2D(x, y, 0.0))
    assert trav.shape == g.shape


def test_where_the_robot_stood_is_no_obstacle() -> None:
    """With stood_margin_m, depth hits under the body (less the margin for pose error) where
    the robot stood are no obstacle; the ring beyond stays. Without it (the default) they
    stay too."""
    for margin in (None, 0.06):
        g = OccupancyGrids(GridConfig(size_m=6.0, stood_margin_m=margin), (0.0, 0.0))
        g.obstacle_hits[:] = 5
        g.mark_footprint(0.0, 0.0, 0.18)
        r, c = g.to_cell(0.0, 0.0)
        rr, cc = np.mgrid[0 : g.shape[0], 0 : g.shape[1]]
        d = np.hypot(rr - r, cc - c) * g.config.resolution_m
        if margin is None:
            assert g.obstacle[d <= 0.18].all()
        else:
            assert not g.obstacle[d <= 0.11].any()
            assert g.obstacle[d >= 0.13].all()


def test_a_blocked_move_marks_the_front_arc() -> None:
    """One cell straight ahead by default; with an arc, the front of the body across it, so
    that the planner does not steer a few degrees aside and bump into the same wall again."""
    for arc_deg in (0.0, 90.0):
        g = _grids()
        g.mark_blocked_ahead(0.0, 0.0, 0.0, 0.18, math.radians(arc_deg))
        rows, cols = np.nonzero(g.blocked)
        xy = g.cells_to_world(np.stack([rows, cols], 1))
        ang = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))
        dist = np.hypot(xy[:, 0], xy[:, 1])
        assert np.all(np.abs(dist - 0.23) < 0.05)
        if arc_deg == 0.0:
            assert len(rows) == 1 and abs(ang[0]) < 10
        else:
            assert ang.min() < -40 and ang.max() > 40 and np.all(np.abs(ang) < 50)
            # no gap the body could steer into: neighbouring marks touch
            order = np.argsort(ang)
            gaps = np.hypot(*np.diff(xy[order], axis=0).T)
            assert gaps.max() <= 1.5 * g.config.resolution_m


def test_a_bump_blocks_where_a_wrong_pose_had_the_robot_stand() -> None:
    """Regression (seed-7-0-002, 23 blocked moves in a row): the pose predicted a move that a
    bump had stopped, so the path walked and the stood disk lay across the obstacle. Neither
    may hide the bump's mark from the planner: it stays an obstacle, and the path walked
    is not traversible within the body radius of it (it still is elsewhere)."""
    g = OccupancyGrids(GridConfig(resolution_m=0.05, size_m=6.0, stood_margin_m=0.06), (0.0, 0.0))
    g.obstacle_hits[:] = 5  # thin monocular depth everywhere: nothing standable but the path
    g.mark_footprint(0.0, 0.0, 0.18)
    g.mark_footprint(0.25, 0.0, 0.18)  # the step that did not happen
    g.mark_footprint(0.0, 0.0, 0.18)  # tracking put the robot back
    g.mark_blocked_ahead(0.0, 0.0, 0.0, 0.18)
    mark = g.to_cell(0.23, 0.0)
    assert g.blocked[mark] and g.stood[mark] and g.visited[mark]
    assert g.obstacle[mark]
    trav = FMMPlanner().traversible(g, Pose2D(0.0, 0.0, 0.0))
    assert not trav[mark] and not trav[g.to_cell(0.15, 0.0)]
    g.clear_blocked()
    trav = FMMPlanner().traversible(g, Pose2D(0.0, 0.0, 0.0))
    assert trav[mark] and trav[g.to_cell(0.15, 0.0)]


def test_a_view_with_stronger_depth_evidence() -> None:
    g = _grids()
    _room(g, door=True)
    g.obstacle_hits[g.obstacle_hits == 5] = 50  # walls: many points
    r, c = g.to_cell(1.5, 0.0)
    g.obstacle_hits[r - 10 : r + 10, c - 3 : c + 1] = 4  # noise across the door
    g.floor_hits[g.to_cell(-1.5, 0.0)] = 3  # a floor-scan obstacle
    g.blocked[g.to_cell(0.0, -1.5)] = True
    g.version += 1
    pose = Pose2D(0.0, 0.0, 0.0)
    planner = FMMPlanner()

    def reachable_frontiers(grids: OccupancyGrids) -> int:
        reach = planner.reach_field(grids, pose)
        return sum(
            np.isfinite(reach[f.cells[:, 0], f.cells[:, 1]]).any() for f in grids.frontiers()
        )

    assert reachable_frontiers(g) == 0
    strong = g.with_min_hits(10)
    assert reachable_frontiers(strong) == 1
    assert strong.obstacle[g.to_cell(-1.5, 0.0)] and strong.obstacle[g.to_cell(0.0, -1.5)]
    assert g.config.min_hits == 2 and g.obstacle[r, c - 1]  # the map itself is unchanged
    # depth ignored: the walls go too, the floor scan's obstacle and the bump stay
    bare = g.with_min_hits(DEPTH_IGNORED)
    assert not bare.obstacle[g.to_cell(0.0, 1.5)]
    assert bare.obstacle[g.to_cell(-1.5, 0.0)] and bare.obstacle[g.to_cell(0.0, -1.5)]


def _fan_estimate(distance_m: float, seen: np.ndarray) -> GeometryEstimate:
    """One row of floor points at distance_m over -30..30 degrees; identity pose, so camera
    coordinates are world coordinates here. Columns where `seen` is False are not confident."""
    ang = np.radians(np.linspace(-30, 30, len(seen)))
    pts = np.stack([distance_m * np.cos(ang), distance_m * np.sin(ang), np.zeros_like(ang)], 1)
    conf = np.where(seen, 5.0, 0.0).astype(np.float32)
    pm = PointMap(pts[None].astype(np.float32), conf[None], stride=1)
    return GeometryEstimate(0, np.eye(4), True, pm, floor_z_m=0.0)


def test_free_space_fan_does_not_bridge_unseen_columns() -> None:
    """Regression: the fan used to be one polygon over all columns that saw floor, so a gap
    between them (a door jamb, a room seen through a door) became free and explored."""
    g = _grids()
    seen = np.ones(31, dtype=bool)
    seen[10:21] = False  # -10..10 degrees hidden
    g.integrate(_fan_estimate(2.5, seen))
    assert not g.known_free[g.to_cell(2.0, 0.0)]
    assert not g.explored[g.to_cell(2.0, 0.0)]
    side = 2.0 * math.tan(math.radians(22))
    assert g.known_free[g.to_cell(2.0 * math.cos(math.radians(22)), side)]
    assert g.known_free[g.to_cell(2.0 * math.cos(math.radians(22)), -side)]


def test_free_space_fan_is_centred_on_cells() -> None:
    """Regression: fan vertices were rounded from cell corners (half a cell off)."""
    g = _grids()
    g.integrate(_fan_estimate(2.0, np.ones(31, dtype=bool)))
    rows, cols = np.nonzero(g.known_free)
    xy = g.cells_to_world(np.stack([rows, cols], 1))
    assert np.hypot(xy[:, 0], xy[:, 1]).max() <= 2.0 + 0.05
    # symmetric about the optical axis up to one cell
    assert abs(xy[:, 1].max() + xy[:, 1].min()) <= 0.05 + 1e-9


def test_escape_cells_stay_traversible_next_to_a_wall() -> None:
    """Regression: a final `clear > relaxed_radius` mask removed the escape cells again, so a
    robot pressed against a wall could only 'move' within its own 3x3 cells."""
    g = _grids()
    g.explored[:] = True
    wall_row, _ = g.to_cell(0.0, 0.10)
    g.obstacle_hits[wall_row, :] = 5
    g._grow(0, 0, g.shape[0] - 1, g.shape[1] - 1)
    planner = FMMPlanner()
    pose = Pose2D(0.0, 0.0, 0.0)
    trav = planner.traversible(g, pose)
    assert not trav[wall_row, :].any()  # never into the wall
    assert trav[g.to_cell(0.25, 0.0)] and trav[g.to_cell(-0.25, 0.0)]
    assert trav[g.to_cell(0.0, -0.25)]  # away from the wall


def test_frontier_value_looks_further_before_using_the_prior() -> None:
    """Regression: a frontier with no valued cell within 0.5 m scored 0 against ~0.4 for the
    others, so the robot left the frontiers it had just found for far-away ones."""
    v = np.full((100, 100), np.nan, np.float32)
    v[50, 65] = 0.45  # 15 cells away: outside the first window, inside the second
    v[50, 52] = 0.2
    assert frontier_value(v, (50, 50), prior=0.3) == pytest.approx(0.2)  # nearest window wins
    v[50, 52] = np.nan
    assert frontier_value(v, (50, 50), prior=0.3) == pytest.approx(0.45)
    assert frontier_value(np.full((100, 100), np.nan, np.float32), (50, 50), 0.3) == 0.3


def _wall(g: OccupancyGrids, x_m: float, y0_m: float, y1_m: float) -> None:
    """An interior wall along x = x_m from y0_m to y1_m."""
    r0, c = g.to_cell(x_m, y0_m)
    r1, _ = g.to_cell(x_m, y1_m)
    g.obstacle_hits[r0 : r1 + 1, c] = 5
    g.version += 1


def test_subgoal_in_sight_round_a_corner() -> None:
    """Regression: the sub-goal 0.5 m along the path lay round a wall's end, the robot
    faced it and its step cut the corner (a bump, then a mark that closed the doorway). The
    first version also turned when a step within the turn tolerance would clip an obstacle:
    with 30-degree turns it swung between two headings that both clipped (20 steps lost)."""
    g = _grids()
    _room(g)
    _wall(g, 0.0, -1.5, 0.3)
    fmm = FMMPlanner()
    pose = Pose2D(-0.3, 0.2, math.pi / 2)
    plan = fmm.plan(g, disk_mask(g, (0.5, -0.8), 0.1), pose)
    assert plan.action is not None and plan.subgoal_xy is not None
    # the line to it keeps the body clear of the wall's end
    clear = g.clearance_m() > fmm.config.radius_m
    assert line_free(clear, g.to_cell(-0.3, 0.2), g.to_cell(*plan.subgoal_xy))
    # and it is not a point beside the robot: the path hugs the inflated wall, and a sight
    # test over the inflated cells alone gave a sub-goal 0.1 m away
    assert math.dist((-0.3, 0.2), plan.subgoal_xy) >= 0.2
    # within the turn tolerance of the sub-goal it steps, whichever side it is on
    sx, sy = plan.subgoal_xy
    to_sub = math.atan2(sy - 0.2, sx + 0.3)
    for off in (-15.0, 15.0):
        p2 = Pose2D(-0.3, 0.2, to_sub + math.radians(off))
        again = fmm.plan(g, disk_mask(g, (0.5, -0.8), 0.1), p2)
        assert again.action == Action.MOVE_FORWARD


def test_approach_cells_see_the_object() -> None:
    """Regression: the robot stopped 0.8 m from an object on the other side of a wall, where
    it could neither verify nor reach it."""
    g = _grids()
    _room(g)
    _wall(g, 0.0, -1.5, 1.0)
    pts = np.array([[0.4, 0.0, 0.4], [0.45, 0.0, 0.4]])
    m = approach_mask(g, pts, 0.8)
    xy = g.cells_to_world(np.argwhere(m))
    assert len(xy) > 50 and (xy[:, 0] > 0.0).all()
    # inside a cluttered block, no standable cell sees it: all cells in reach count
    r0, c0 = g.to_cell(0.0, -0.6)
    r1, c1 = g.to_cell(1.0, 0.6)
    rows, cols = g.cells_of(pts)[:2]
    g.obstacle_hits[r0 : r1 + 1, c0 : c1 + 1] = 5
    g.obstacle_hits[rows, cols] = 5
    g.version += 1
    standable = g.clearance_m() > 0.21
    boxed = approach_mask(g, pts, 0.8, standable)
    assert boxed[g.to_cell(-0.3, 0.0)] and standable[g.to_cell(-0.3, 0.0)]


def test_an_objects_mapped_foot_does_not_hide_it() -> None:
    """Regression: with the floor scan, a bed's foot is mapped as obstacle cells 0.2 m in
    front of (and beside) the points depth put on its top; they hid the bed from every cell
    on its near side, so its only approach cells were behind it (the preset smoke episode
    never arrived). Obstacles within own_margin_m of an object's points are its own."""
    g = _grids()
    _room(g, half=2.5)
    xs, ys = np.meshgrid(np.linspace(0.5, 1.2, 8), np.linspace(-0.5, 0.5, 11))
    pts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.5)], 1)
    _wall(g, 0.3, -0.7, 0.7)  # the foot in front
    for y in (-0.7, 0.7):  # and along its sides
        r, c0 = g.to_cell(0.3, y)
        _, c1 = g.to_cell(1.4, y)
        g.obstacle_hits[r, c0 : c1 + 1] = 5
    g.version += 1
    front = g.to_cell(-0.1, 0.0)
    tight = approach_mask(g, pts, 0.8, own_margin_m=0.1)
    assert tight.any() and not tight[front]
    assert (g.cells_to_world(np.argwhere(tight))[:, 0] > 0.3).all()  # none in front
    wide = approach_mask(g, pts, 0.8, own_margin_m=0.3)
    assert wide[front]
    assert get_preset("rgb").navigator.planner.own_margin_m == 0.3


def test_object_given_up_is_retried_when_seen_close() -> None:
    g = _grids()
    _room(g)
    goal_feat = np.array([1.0, 0.0], np.float32)
    near = _object(np.array([[0.6, 0.0, 0.4], [0.65, 0.0, 0.4]]), goal_feat, 0.9, oid=1)
    planner = HierarchicalPlanner(PlannerConfig())
    planner.ban(object_key(1), BanReason.NO_PROGRESS)
    near.last_step = 3  # detected at an earlier step: the ban stays
    assert planner.select(_ctx(g, [near], step=5)) is None  # (a closed room: nothing else)
    assert object_key(1) in planner.blacklist
    near.last_step = 5  # detected now, close by: tried again
    t = planner.select(_ctx(g, [near], step=5))
    assert t is not None and t.object_id == 1 and object_key(1) not in planner.blacklist


def test_a_detour_restarts_the_progress_count() -> None:
    """Regression: a video showed a way to the bed that a wall closed; the robot turned
    round and took the longer way, closing in on it step by step, but never got nearer
    than it had been before the wall was seen, and the bed was given up for want of
    progress (the contextual test episode took 265 steps instead of 64). Progress counts
    from the new length of the way once it grows by detour_m; a target that gets no nearer
    is still given up."""
    g = _grids()
    _room(g)
    goal_feat = np.array([1.0, 0.0], np.float32)
    bed = _object(np.array([[1.2, 0.0, 0.4], [1.25, 0.0, 0.4]]), goal_feat, 0.9, oid=1)
    base = _ctx(g, [bed], step=10)  # last detected at step 0, not now
    steps = iter(range(10, 100))

    def at(extra_m: float) -> PlanContext:
        return replace(base, reach=base.reach + np.float32(extra_m), step=next(steps))

    planner = HierarchicalPlanner(PlannerConfig(stall_steps=3))
    for _ in range(2):  # chosen, then measured
        assert planner.select(at(0.0)).object_id == 1  # type: ignore[union-attr]
    for k in range(8):  # the way is 2 m longer, and the robot gains 0.3 m a step
        t = planner.select(at(2.0 - 0.3 * k))
        assert t is not None and t.object_id == 1, k
    for _ in range(5):  # then it gets no nearer
        t = planner.select(at(-0.4))
    assert planner.blacklist.get(object_key(1)) == BanReason.NO_PROGRESS


def test_the_object_being_approached_keeps_the_goal() -> None:
    """Regression: two fragments of one bed took turns as the goal, each a little nearer
    in turn, until both failed verification; a new one must be nearer by a margin."""
    g = _grids(8.0)
    _room(g, half=3.0)
    goal_feat = np.array([1.0, 0.0], np.float32)
    # approached from 0.8 m: a's nearest approach cell is 1.7 m away, b's 1.9 m
    a = _object(np.array([[2.5, 0.0, 0.4], [2.55, 0.0, 0.4]]), goal_feat, 0.9, oid=1)
    b = _object(np.array([[-2.7, 0.0, 0.4], [-2.75, 0.0, 0.4]]), goal_feat, 0.9, oid=2)
    planner = HierarchicalPlanner(PlannerConfig(object_hysteresis_m=1.0))
    t = planner.select(_ctx(g, [a]))
    assert t is not None and t.object_id == 1
    # b is about as near (0.5 m nearer): the goal stays
    b.points = np.array([[-2.0, 0.0, 0.4], [-2.05, 0.0, 0.4]])
    t = planner.select(_ctx(g, [a, b]))
    assert t is not None and t.object_id == 1
    # b is right here (over 1 m nearer): it takes over
    b.points = np.array([[-0.05, 0.0, 0.4], [0.0, 0.0, 0.4]])
    t = planner.select(_ctx(g, [a, b]))
    assert t is not None and t.object_id == 2
    # without hysteresis the slightly nearer one wins at once
    planner = HierarchicalPlanner(PlannerConfig(object_hysteresis_m=0.0))
    b.points = np.array([[-2.0, 0.0, 0.4], [-2.05, 0.0, 0.4]])
    assert planner.select(_ctx(g, [a])).object_id == 1  # type: ignore[union-attr]
    t = planner.select(_ctx(g, [a, b]))
    assert t is not None and t.object_id == 2


def test_clearing_collision_marks_reopens_a_doorway() -> None:
    g = _grids()
    _room(g, door=True)
    r, c = g.to_cell(1.5, 0.0)
    g.blocked[r - 10 : r + 10, c] = True  # bumps marked all along the door
    g.version += 1
    fmm = FMMPlanner()
    outside = disk_mask(g, (2.2, 0.0), 0.1)
    assert fmm.plan(g, outside, Pose2D(0.0, 0.0, 0.0)).action is None
    assert g.clear_blocked() == 20 and not g.blocked.any()
    assert fmm.plan(g, outside, Pose2D(0.0, 0.0, 0.0)).action == Action.MOVE_FORWARD
    assert g.clear_blocked() == 0


def test_subgoal_ahead_on_a_speckled_map() -> None:
    """Regression: on a monocular map speckled with one-cell obstacles, the FMM path hugs
    their inflated rims, and a sight test over the inflated cells cut the sub-goal to a cell
    or two from the robot; its heading then swung between turns (four rgb episodes found in
    47 to 93 steps before hit the step limit)."""
    g = _grids()
    _room(g)
    rng = np.random.default_rng(3)
    lo, hi = g.to_cell(-1.2, -1.2), g.to_cell(1.2, 1.2)
    specks = rng.integers(lo[0], hi[0], size=(40, 2))
    g.obstacle_hits[specks[:, 0], specks[:, 1]] = 5
    g.version += 1
    fmm = FMMPlanner()
    goal = disk_mask(g, (1.1, 1.1), 0.1)
    clear = fmm.standable(g)
    near = []
    for x in np.linspace(-1.1, 0.5, 9):
        for y in np.linspace(-1.1, 0.5, 9):
            if not clear[g.to_cell(x, y)]:
                continue
            plan = fmm.plan(g, goal, Pose2D(float(x), float(y), 0.0))
            if plan.subgoal_xy is not None:
                near.append(math.dist((x, y), plan.subgoal_xy))
    assert len(near) >= 25
    assert min(near) >= 0.2


def _goal_way(g: OccupancyGrids, goal: MappedObject, planner: HierarchicalPlanner) -> float:
    """The path length (m) from the origin to the goal target the planner picks for goal."""
    ctx = _ctx(g, [goal])
    t = planner.select(ctx)
    assert t is not None and t.mode == Mode.GOAL and t.object_id == goal.id
    return float(ctx.reach[t.goal_mask].min())


def test_an_unconfirmed_arrival_approaches_closer() -> None:
    """An object whose foot did not confirm the arrival (monocular depth maps its near
    surface, or bled in front of it) is approached to approach_closer_m from then on, once."""
    g = _grids()
    _room(g)
    pts = np.array([[1.0, 0.0, 0.4], [1.0, 0.05, 0.4]])
    goal = _object(pts, np.array([1.0, 0.0], np.float32), 0.9, oid=3)
    planner = HierarchicalPlanner(PlannerConfig(approach_m=0.8, approach_closer_m=0.5))

    far = _goal_way(g, goal, planner)
    assert planner.approach_closer(3) and not planner.approach_closer(3)
    assert _goal_way(g, goal, planner) == pytest.approx(far + 0.3, abs=0.08)
    # without a closer distance there is no second stage
    assert not HierarchicalPlanner(PlannerConfig()).approach_closer(3)


@pytest.mark.parametrize("wall", [False, True])
def test_a_closer_approach_goes_to_the_foot_seen_out_of_range(wall: bool) -> None:
    """Regression (seed-1-0-000, `rgb`): depth that bled in front of a chair put its
    points round the robot, and its foot, seen 1.3 m off, refused the step closer (a
    mapped obstacle one step ahead). The closer approach went by the points, so the robot
    stopped where it stood, 0.15 m out of range. Now it goes to approach_m of that foot,
    unless the path there is longer than foot_detour_m (a wall between: it went 7 m round
    a coffee table through cells the map had guessed, seed-103-0-003), when it goes by the
    points as before."""
    g = _grids()
    _room(g)
    if wall:
        # a wall at x = 0.6 m with a way round only at its north end
        lo, hi = g.to_cell(0.6, -1.5), g.to_cell(0.6, 0.9)
        g.obstacle_hits[lo[0] : hi[0] + 1, lo[1] - 1 : lo[1] + 1] = 5
        g._grow(0, 0, g.shape[0] - 1, g.shape[1] - 1)
    bled = np.array([[0.3, 0.0, 0.4], [0.3, 0.05, 0.4]])
    goal = _object(bled, np.array([1.0, 0.0], np.float32), 0.9, oid=3)
    planner = HierarchicalPlanner(PlannerConfig(approach_m=0.8, approach_closer_m=0.5))

    assert _goal_way(g, goal, planner) == pytest.approx(0.0, abs=0.01)
    assert planner.approach_closer(3, (1.3, 0.0))
    assert planner.foot_of(3) == (1.3, 0.0)
    assert _goal_way(g, goal, planner) == pytest.approx(0.0 if wall else 0.5, abs=0.08)


def test_a_frontier_the_robot_stood_at_stays_visited() -> None:
    """Regression (seed-0-0-004, `rgb`): a patch of floor beside the robot that the camera
    never sees (it sees the floor only beyond about a meter) borders a frontier. Within
    frontier_visited_m of the robot it is left out, one step away it was the best again,
    and the robot turned round to it and back for 50 steps. A frontier the robot has stood
    at is visited and stays so: from a step away the door is kept, not the patch."""
    g = _grids()
    _room(g, half=0.8, door=True)
    hole = g.to_cell(0.15, 0.0)
    g.explored[hole[0] : hole[0] + 2, hole[1] : hole[1] + 2] = False  # unseen floor

    def ctx_at(x_m: float) -> PlanContext:
        reach = FMMPlanner().reach_field(g, Pose2D(x_m, 0.0, 0.0))
        return replace(_ctx(g, []), reach=reach)

    def is_patch(t: Target | None) -> bool:
        return t is not None and math.dist(t.xy, (0.15, 0.0)) < 0.3

    assert len(g.frontiers()) == 2
    planner = HierarchicalPlanner(PlannerConfig())
    assert is_patch(planner.select(ctx_at(-0.4)))  # the nearer of the two
    # standing at it (every reachable cell within 0.3 m): the door
    door = planner.select(ctx_at(0.0))
    assert door is not None and door.xy[0] > 0.7
    for _ in range(3):  # a step back, and forth: still the door
        for x in (-0.4, 0.0):
            t = planner.select(ctx_at(x))
            assert t is not None and not is_patch(t), (x, t.description)
    # a second chance once nothing else is left, like any frontier given up
    assert planner.forgive_frontiers()


@dataclass(frozen=True)
class _GoalAt:
    """A GoalDistance: straight-line distance to one point (a hand-made ground truth)."""

    xy: tuple[float, float]

    def distance_m(self, xy: tuple[float, float]) -> float:
        return math.dist(self.xy, xy)


@dataclass(frozen=True)
class _NoWayWest(_GoalAt):
    """No way on from the west half (inf), else the straight line."""

    def distance_m(self, xy: tuple[float, float]) -> float:
        return math.inf if xy[0] < 0 else super().distance_m(xy)


def test_oracle_frontier_heads_for_the_goal_not_the_nearest_door() -> None:
    g = _grids(8.0)
    _room(g, door=True)
    lo, hi = g.to_cell(-1.5, -1.5), g.to_cell(1.5, 1.5)
    mid = (lo[0] + hi[0]) // 2
    g.obstacle_hits[mid - 10 : mid + 10, lo[1]] = 0  # a west door as well
    g._grow(0, 0, g.shape[0] - 1, g.shape[1] - 1)
    reach = FMMPlanner().reach_field(g, Pose2D(-0.8, 0.0, 0.0))
    ctx = replace(_ctx(g, []), reach=reach)
    assert len(g.frontiers()) == 2

    def pick(choice: FrontierChoice, goal: _GoalAt | None = None) -> Target:
        planner = HierarchicalPlanner(PlannerConfig(frontier_choice=choice), goal)
        t = planner.select(ctx)
        assert t is not None and t.mode == Mode.EXPLORE
        return t

    assert pick(FrontierChoice.NEAREST).xy[0] < -1.0  # the west door, 0.7 m away
    # the goal lies 3 m east: through the east door the way is shorter overall
    assert pick(FrontierChoice.ORACLE, _GoalAt((4.5, 0.0))).xy[0] > 1.0
    assert pick(FrontierChoice.ORACLE, _GoalAt((-4.5, 0.0))).xy[0] < -1.0
    # no true way on from the near door (a gap the map has wrong): the far one, with a way
    no_way_west = _NoWayWest((-4.5, 0.0))
    assert pick(FrontierChoice.ORACLE, no_way_west).xy[0] > 1.0
    # no way from either: the nearer door, with a finite score (it goes out in step events)
    t = pick(FrontierChoice.ORACLE, _GoalAt((math.inf, 0.0)))
    assert t.xy[0] < -1.0 and math.isfinite(t.value)
    with pytest.raises(ValueError, match="goal_distance"):
        HierarchicalPlanner(PlannerConfig(frontier_choice=FrontierChoice.ORACLE))


def test_paths_keep_off_walls_with_the_clearance_ramp() -> None:
    """The shortest path round a wall's end hugs the inflated wall (0.21 m from it), where a
    few centimetres of map or actuation error is a bump; with clearance_ramp_m it passes
    wider, while the travel distance the planners compare stays the metric one."""
    g = _grids()
    _room(g)
    _wall(g, 0.0, -1.5, 0.3)
    pose = Pose2D(-0.8, -0.8, math.pi / 2)
    goal = disk_mask(g, (0.8, -0.8), 0.1)
    clear = g.clearance_m()

    def path_clearance(planner: FMMPlanner) -> tuple[float, float]:
        reach = planner.reach_field(g, pose)
        plan = planner.plan(g, goal, pose, reach)
        assert plan.action == Action.MOVE_FORWARD
        cand = np.flatnonzero((goal & np.isfinite(reach)).ravel())
        end = divmod(int(cand[np.argmin(reach.ravel()[cand])]), g.shape[1])
        path = descend(planner.path_field(g, pose, reach, plan.distance_m), end)
        assert path[-1] == g.to_cell(pose.x_m, pose.y_m)
        return min(float(clear[p]) for p in path), plan.distance_m

    tight, d0 = path_clearance(FMMPlanner())
    wide, d1 = path_clearance(
        FMMPlanner(LocalPlannerConfig(clearance_ramp_m=0.2, clearance_min_speed=0.25))
    )
    assert tight < 0.23
    assert wide > 0.3
    assert d1 == d0


def test_a_doorway_narrower_than_the_ramp_stays_passable() -> None:
    """Everywhere in a 0.6 m doorway is slower than open floor; the way through it is
    still taken (speed never reaches 0 inside the inflation's clearance)."""
    g = _grids()
    _room(g)
    r0, c = g.to_cell(0.0, -1.5)
    r1, _ = g.to_cell(0.0, 1.5)
    rd0, _ = g.to_cell(0.0, -0.3)
    rd1, _ = g.to_cell(0.0, 0.3)
    g.obstacle_hits[r0:rd0, c] = 5
    g.obstacle_hits[rd1 + 1 : r1 + 1, c] = 5
    g.version += 1
    planner = FMMPlanner(LocalPlannerConfig(clearance_ramp_m=0.2, clearance_min_speed=0.25))
    pose = Pose2D(-0.8, 0.0, 0.0)
    plan = planner.plan(g, disk_mask(g, (0.8, 0.0), 0.1), pose)
    assert plan.action == Action.MOVE_FORWARD
    assert plan.subgoal_xy is not None and plan.subgoal_xy[0] > pose.x_m + 0.2


def test_clearance_ramp_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="clearance_min_speed"):
        LocalPlannerConfig(clearance_ramp_m=0.15, clearance_min_speed=0.0)
    with pytest.raises(ValueError, match="clearance_ramp_m"):
        LocalPlannerConfig(clearance_ramp_m=-0.1)


def test_a_doorway_only_the_path_walked_passes_stays_open_behind_the_robot() -> None:
    """Regression (seed-8-0-003, `rgb`): the robot came through a doorway that its map
    inflates shut, along a diagonal path. The path is stamped 8-connected and the marching
    steps to side neighbours only, so the path walked led nowhere and the doorway closed
    behind it; it is widened by a cell now. Collision marks beside the path (the frame
    clipped on the way in) close it, except when retracing: the robot gave up there with
    half its steps left."""
    g = _grids()
    _room(g)
    r0, c = g.to_cell(1.5, -0.1)
    r1, _ = g.to_cell(1.5, 0.15)
    g.obstacle_hits[r0:r1, c] = 0  # a 0.25 m gap: shut by the 0.21 m inflation
    for x, y in ((1.1, -0.3), (1.9, 0.3)):
        g.mark_footprint(x, y, 0.05)
    rm, cm = g.to_cell(1.5, 0.0)
    assert g.visited[rm - 1 : rm + 2, cm].any()  # the path crosses the doorway
    v = g.visited
    # a diagonal step with neither side cell walked: no side-neighbour link there
    assert (v[:-1, :-1] & v[1:, 1:] & ~v[1:, :-1] & ~v[:-1, 1:]).any()
    g.version += 1
    fmm = FMMPlanner()
    pose = Pose2D(1.0, -0.3, 0.0)
    outside = g.to_cell(2.2, 0.3)
    walked = fmm.reach_field(g, pose)
    assert 1.2 < walked[outside] < 1.6  # along the path: 1.0 m of it, then 0.3 m on
    plan = fmm.plan(g, disk_mask(g, (2.2, 0.3), 0.1), pose, walked)
    assert plan.action is not None and plan.subgoal_xy is not None
    assert plan.subgoal_xy[0] > pose.x_m + 0.2
    g.blocked[rm - 2 : rm + 3, cm] = True  # the frame clipped in the doorway
    g.version += 1
    assert not np.isfinite(fmm.reach_field(g, pose)[outside])
    assert not np.isfinite(fmm.reach_field(g, pose, relaxed=1)[outside])
    assert np.isfinite(fmm.reach_field(g, pose, retrace=True)[outside])


def test_sight_is_blocked_by_a_mapped_wall_between() -> None:
    g = _grids()
    _room(g)
    inside, outside = np.array([0.0, 0.0]), np.array([2.2, 0.3])
    assert g.sight_blocked(inside, outside)  # across the east wall
    assert not g.sight_blocked(inside, np.array([1.0, 0.5]))
    # the last skip_end_m is what is looked at: an object against the wall is not hidden by it
    assert not g.sight_blocked(inside, np.array([1.55, 0.0]))
    assert g.sight_blocked(inside, np.array([1.55, 0.0]), skip_end_m=0.0)


def test_relaxed_inflations_are_tried_largest_first() -> None:
    """The fallbacks for a robot that reaches nothing with the full inflation squeeze
    through the widest gap first: relaxed=k inflates by the k-th of relaxed_radii_m. A
    monocular map's speckles leave gaps the body cannot take at the smallest clearance, and
    a path through one of them opened and closed from one step to the next
    (seed-107-0-003)."""
    g = _grids()
    _room(g)
    lo, hi = g.to_cell(-1.5, -1.5), g.to_cell(1.5, 1.5)
    mid = (lo[0] + hi[0]) // 2
    g.obstacle_hits[mid - 3 : mid + 4, lo[1]] = 0  # west: 7 free cells, clearance 0.20 m
    g.obstacle_hits[mid - 3 : mid + 3, hi[1]] = 0  # east: 6 free cells, clearance 0.15 m
    g.version += 1
    fmm = FMMPlanner(LocalPlannerConfig(relaxed_radii_m=(0.19, 0.14)))
    pose = Pose2D(0.0, 0.0, 0.0)
    west, east = g.to_cell(-1.8, 0.0), g.to_cell(1.8, 0.0)
    full = fmm.reach_field(g, pose)
    assert not np.isfinite(full[west]) and not np.isfinite(full[east])  # 0.21 m shuts both
    first = fmm.reach_field(g, pose, relaxed=1)
    assert first[west] < 2.2 and first[east] > 5.0  # out west, then round the room
    second = fmm.reach_field(g, pose, relaxed=2)
    assert second[west] < 2.2 and second[east] < 2.2  # straight through either gap
    with pytest.raises(ValueError, match=r"relaxed must be 0\.\.2"):
        fmm.traversible(g, pose, relaxed=3)


@pytest.mark.parametrize("radii", [(0.15, 0.17), (0.25,), (0.0,)])
def test_relaxed_radii_must_decrease_below_the_inflation(radii: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="relaxed_radii_m"):
        LocalPlannerConfig(relaxed_radii_m=radii)
