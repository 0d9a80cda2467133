"""Arrival at a target (ranger/planning/arrival.py) on hand-made maps and objects."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ranger.envs.base import Action
from ranger.mapping.grids import GridConfig, OccupancyGrids
from ranger.mapping.ground_contact import GroundContactConfig, SeenFoot
from ranger.mapping.object_map import MappedObject, ObjectMap, ObjectObservation
from ranger.planning.arrival import Arrival
from ranger.planning.fmm import Pose2D
from ranger.planning.high_level import (
    BanReason,
    HierarchicalPlanner,
    Mode,
    PlannerConfig,
    Target,
    frontier_key,
    object_key,
)


def _grids() -> OccupancyGrids:
    return OccupancyGrids(GridConfig(resolution_m=0.05, size_m=6.0), (0.0, 0.0))


def _cube(x_m: float, y_m: float, z_m: float = 0.4) -> np.ndarray:
    g = np.arange(-0.2, 0.2001, 0.05)
    xx, yy, zz = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([xx.ravel() + x_m, yy.ravel() + y_m, zz.ravel() + z_m], axis=1)


def _target(g: OccupancyGrids, mode: Mode, xy: tuple[float, float], oid: int | None) -> Target:
    key = object_key(oid) if oid is not None else frontier_key((10, 10))
    return Target(mode, key, np.zeros(g.shape, dtype=bool), xy, object_id=oid)


def _map_with(o: MappedObject, video: bool = False) -> tuple[ObjectMap, int]:
    m = ObjectMap()
    if video:
        (oid,) = m.absorb([o], np.eye(4), step=0)  # a video's copy: unverified
    else:
        (oid,) = m.update([ObjectObservation(o.label, o.confidence, o.points, o.feature)], 0)
    return m, oid


def test_a_frontier_reached_is_visited() -> None:
    g, planner = _grids(), HierarchicalPlanner()
    arrival = Arrival(GroundContactConfig(), verify_looks=16, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.EXPLORE, (1.0, 0.0), None)
    assert arrival.act(Pose2D(0.0, 0.0, 0.0), t, 0, planner, ObjectMap(), g, []) is None
    assert planner.blacklist[t.key] == BanReason.VISITED


def test_a_goal_is_faced_then_stopped_at() -> None:
    g, planner = _grids(), HierarchicalPlanner()
    bed = MappedObject(0, _cube(0.0, 1.0), np.ones(4), 0.9, Counter(bed=3), 3)
    objects, oid = _map_with(bed)
    arrival = Arrival(GroundContactConfig(), verify_looks=16, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.GOAL, (0.0, 1.0), oid)
    # facing +x, the bed lies 90 degrees to the left
    assert arrival.act(Pose2D(0.0, 0.0, 0.0), t, 0, planner, objects, g, []) == Action.TURN_LEFT
    facing = Pose2D(0.0, 0.0, math.pi / 2)
    assert arrival.act(facing, t, 1, planner, objects, g, []) == Action.STOP


def test_an_unconfirmed_video_object_is_given_up_after_the_looks() -> None:
    """Regression (6fd26bb): an object to verify that is never in view (behind a wall) had
    the robot turn on the spot until the target's step budget ran out."""
    g, planner = _grids(), HierarchicalPlanner()
    plant = MappedObject(0, _cube(1.0, 0.0, z_m=0.8), np.ones(4), 0.9, Counter(plant=2), 2)
    objects, oid = _map_with(plant, video=True)
    arrival = Arrival(GroundContactConfig(), verify_looks=5, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.VERIFY, (1.0, 0.0), oid)
    pose = Pose2D(0.0, 0.0, 0.0)
    turns = [arrival.act(pose, t, step, planner, objects, g, []) for step in range(5)]
    # looks to both sides, two turns each way
    assert turns == [Action.TURN_LEFT] * 2 + [Action.TURN_RIGHT] * 2 + [Action.TURN_LEFT]
    assert arrival.act(pose, t, 5, planner, objects, g, []) is None
    assert planner.blacklist[t.key] == BanReason.NOT_CONFIRMED
    assert objects.get(oid) is None  # the video's object is dropped, not kept as seen


def test_a_far_foot_is_closed_in_on_unless_the_body_would_touch_an_obstacle() -> None:
    contact = GroundContactConfig(enabled=True, close_in_m=0.9, forward_step_m=0.25)
    sofa = MappedObject(0, _cube(1.0, 0.0), np.ones(4), 0.9, Counter(sofa=3), 3)
    level, down = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0, pitch_rad=-0.5)
    # the foot seen 1.6 m ahead: 0.7 m too far, three steps
    feet = [SeenFoot(0, "sofa", (1.6, 0.0), step=3)]
    for blocked in (False, True):
        g, planner = _grids(), HierarchicalPlanner()
        if blocked:
            r, c = g.to_cell(0.35, 0.0)  # just past the first step, off the sofa's points
            g.obstacle_hits[r, c] = 5
            g._grow(r, c, r, c)
        objects, oid = _map_with(sofa)
        arrival = Arrival(contact, verify_looks=16, tau_obs=4, radius_m=0.18)
        t = _target(g, Mode.GOAL, (1.0, 0.0), oid)
        assert arrival.act(level, t, 0, planner, objects, g, feet) == Action.LOOK_DOWN
        assert arrival.act(down, t, 1, planner, objects, g, feet) == Action.LOOK_UP
        step = arrival.act(level, t, 2, planner, objects, g, feet)
        if blocked:
            # no step into the obstacle: look again instead
            assert step == Action.LOOK_DOWN
        else:
            assert step == Action.MOVE_FORWARD
            moves = [arrival.act(level, t, s, planner, objects, g, feet) for s in (3, 4)]
            assert moves == [Action.MOVE_FORWARD] * 2


def test_an_arrival_refused_short_of_the_foot_hands_the_foot_to_the_planner() -> None:
    """Regression (seed-1-0-000, `rgb`): the step closer to a foot seen out of range was
    refused both rounds, and the closer approach went by the object's points, which had
    bled round the robot. The planner gets the foot to approach instead."""
    contact = GroundContactConfig(enabled=True, close_in_m=0.9, forward_step_m=0.25)
    sofa = MappedObject(0, _cube(1.0, 0.0), np.ones(4), 0.9, Counter(sofa=3), 3)
    level, down = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0, pitch_rad=-0.5)
    feet = [SeenFoot(0, "sofa", (1.6, 0.0), step=3)]
    g = _grids()
    r, c = g.to_cell(0.35, 0.0)
    g.obstacle_hits[r, c] = 5
    g._grow(r, c, r, c)
    planner = HierarchicalPlanner(PlannerConfig(approach_closer_m=0.6))
    objects, oid = _map_with(sofa)
    arrival = Arrival(contact, verify_looks=16, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.GOAL, (1.0, 0.0), oid)
    acts = [
        arrival.act(pose, t, k, planner, objects, g, feet)
        for k, pose in enumerate((level, down, level, down, level))
    ]
    assert acts == [Action.LOOK_DOWN, Action.LOOK_UP, Action.LOOK_DOWN, Action.LOOK_UP, None]
    assert planner.foot_of(oid) == (1.6, 0.0)


def test_a_foot_seen_within_the_success_range_is_stopped_at() -> None:
    """Regression (seed-6-0-000): the chair's foot was seen 0.96 m off, the robot 0.88 m
    from the chair's footprint and in ObjectNav's 1 m already; the default 0.9 m had it try
    to step closer, be refused by an obstacle ahead and go round for 30 more steps. The
    default now takes a foot at up to 1 m as the arrival."""
    contact = GroundContactConfig(enabled=True)
    chair = MappedObject(0, _cube(1.2, 0.0), np.ones(4), 0.9, Counter(chair=3), 3)
    level, down = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0, pitch_rad=-0.5)
    g, planner = _grids(), HierarchicalPlanner()
    objects, oid = _map_with(chair)
    t = _target(g, Mode.GOAL, (1.2, 0.0), oid)
    for foot_m, after_look in ((0.96, Action.STOP), (1.1, Action.LOOK_UP)):
        arrival = Arrival(contact, verify_looks=16, tau_obs=4, radius_m=0.18)
        feet = [SeenFoot(0, "chair", (foot_m, 0.0), step=3)]
        assert arrival.act(level, t, 0, planner, objects, g, feet) == Action.LOOK_DOWN
        # in range: nothing more to do but stop; farther: level the camera to step closer
        assert arrival.act(down, t, 1, planner, objects, g, feet) == after_look


def test_a_refused_closing_step_ends_the_steps() -> None:
    """Regression (seed-2-ctx0-001): a tv monitor's foot was seen 4 m off (the monitor
    stands on a stand, and its lowest pixel is no floor contact), so the robot, 1.2 m from
    the monitor, set 13 steps to take; at 0.36 m, with steps left, the stand under the
    monitor's points passed the clearance check, and it pushed into it ten times. A refused
    step ends the steps, and the robot looks again."""
    contact = GroundContactConfig(enabled=True, forward_step_m=0.25)
    tv = MappedObject(0, _cube(1.0, 0.0, z_m=0.8), np.ones(4), 0.9, Counter(tv_monitor=3), 3)
    level, down = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0, pitch_rad=-0.5)
    feet = [SeenFoot(0, "tv_monitor", (4.0, 0.0), step=3)]
    g, planner = _grids(), HierarchicalPlanner()
    objects, oid = _map_with(tv)
    arrival = Arrival(contact, verify_looks=16, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.GOAL, (1.0, 0.0), oid)
    assert arrival.act(level, t, 0, planner, objects, g, feet) == Action.LOOK_DOWN
    assert arrival.act(down, t, 1, planner, objects, g, feet) == Action.LOOK_UP
    assert arrival.act(level, t, 2, planner, objects, g, feet) == Action.MOVE_FORWARD
    assert arrival.act(level, t, 3, planner, objects, g, feet) == Action.MOVE_FORWARD
    # the second step did not happen: no third push, the second look instead
    refused = arrival.act(level, t, 4, planner, objects, g, feet, blocked=True)
    assert refused == Action.LOOK_DOWN


def test_the_closing_steps_turn_to_a_foot_seen_aside() -> None:
    """Regression: the close-in steps went along the heading, which faced the object's mapped
    centre, while the foot that sent them can lie far aside (depth and pose error map an
    object off where it stands), so the steps passed the object. The robot turns to the
    foot first, unless it lies within face_foot_rad of the heading."""
    bed = MappedObject(0, _cube(1.0, 0.0), np.ones(4), 0.9, Counter(bed=3), 3)
    level, down = Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0, pitch_rad=-0.5)
    for foot_xy, face, first in (
        ((1.5, 0.9), math.radians(15.0), Action.TURN_LEFT),  # 31 degrees to the left
        ((1.5, -0.9), math.radians(15.0), Action.TURN_RIGHT),
        ((1.7, 0.3), math.radians(15.0), Action.MOVE_FORWARD),  # 10 degrees: step on
        ((1.5, 0.9), None, Action.MOVE_FORWARD),  # never turned to: along the heading
    ):
        contact = GroundContactConfig(enabled=True, face_foot_rad=face)
        g, planner = _grids(), HierarchicalPlanner()
        objects, oid = _map_with(bed)
        arrival = Arrival(contact, verify_looks=16, tau_obs=4, radius_m=0.18)
        feet = [SeenFoot(0, "bed", foot_xy, step=3)]
        t = _target(g, Mode.GOAL, (1.0, 0.0), oid)
        assert arrival.act(level, t, 0, planner, objects, g, feet) == Action.LOOK_DOWN
        assert arrival.act(down, t, 1, planner, objects, g, feet) == Action.LOOK_UP
        assert arrival.act(level, t, 2, planner, objects, g, feet) == first, (foot_xy, face)
        if first != Action.MOVE_FORWARD:
            # faced (turn done): the steps go on toward the foot
            yaw = math.atan2(foot_xy[1], foot_xy[0])
            facing = Pose2D(0.0, 0.0, yaw)
            assert arrival.act(facing, t, 3, planner, objects, g, feet) == Action.MOVE_FORWARD


def test_the_turns_back_between_looks_count_as_looks() -> None:
    """Regression (seed-107-0-004, `rgb`): each look turns 30 degrees, beyond the 25 degree
    facing tolerance, so every other step turned back to face the object, uncounted. The
    looks took twice verify_looks steps, and the planner's stall rule ended them first."""
    g, planner = _grids(), HierarchicalPlanner()
    plant = MappedObject(0, _cube(1.0, 0.0, z_m=0.8), np.ones(4), 0.9, Counter(plant=2), 2)
    objects, oid = _map_with(plant, video=True)
    arrival = Arrival(GroundContactConfig(), verify_looks=5, tau_obs=4, radius_m=0.18)
    t = _target(g, Mode.VERIFY, (1.0, 0.0), oid)
    yaw, turn = 0.0, {Action.TURN_LEFT: math.radians(30), Action.TURN_RIGHT: -math.radians(30)}
    actions = []
    for step in range(20):
        a = arrival.act(Pose2D(0.0, 0.0, yaw), t, step, planner, objects, g, [])
        actions.append(a)
        if a is None:
            break
        yaw += turn[a]
    # the looks and the turns back alike: verify_looks + 1 steps, then given up
    assert len(actions) == 7 and actions[-1] is None
    assert planner.blacklist[t.key] == BanReason.NOT_CONFIRMED
