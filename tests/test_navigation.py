"""Perception backends, the navigator end to end per preset, map images, the eval runner."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np
import pytest

from ranger.envs.base import Action
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.scene import SceneObject
from ranger.envs.sim.views import look_at_object
from ranger.eval.runner import EvalConfig, format_table, run_eval
from ranger.mapping.floor_scan import FloorScan
from ranger.mapping.grids import OccupancyGrids
from ranger.mapping.object_map import ObjectObservation
from ranger.navigator import ObjectSummary, StepEvent, StopReason
from ranger.perception.models.config import ModelPerceptionConfig
from ranger.perception.sim_sensor import (
    SimDetectorNoise,
    SimEmbedder,
    SimMaskSegmenter,
    SimSemanticDetector,
)
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import PRESETS, GeometryKind, Preset, build_sim_navigator, get_preset
from ranger.viz.maps import MAX_SIDE_PX, render_nav_map, render_value_map
from tests.helpers import box_room_scene, easy_start, tuned


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


@pytest.fixture(scope="module")
def world(small_scene) -> SimWorld:  # type: ignore[no-untyped-def]
    return SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))


def test_text_encoder_is_offline_and_semantic(text: MiniLMTextEncoder) -> None:
    e = text.encode(["toilet", "the toilet", "sofa", "couch"])
    assert e.shape == (4, 384)
    assert np.allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    assert e[0] @ e[1] > 0.8 and e[2] @ e[3] > 0.8 and e[0] @ e[2] < 0.6


def test_semantic_sensor(world: SimWorld, text: MiniLMTextEncoder) -> None:
    bed = world.scene.objects_of("bed")[0]
    env = SimEnv(world)
    start = look_at_object(world, bed)
    assert start is not None
    frame = env.reset(start)
    clean = SimSemanticDetector(env.privileged, text, SimDetectorNoise(enabled=False))
    dets = clean.detect(frame, ["bed", "chair"])
    assert [d.label for d in dets].count("bed") == 1 and all(
        d.label in ("bed", "chair") for d in dets
    )
    assert all(0.05 <= d.score <= 0.99 for d in dets)
    masks = SimMaskSegmenter(env.privileged).segment(frame, dets)
    bed_mask = masks[[d.label for d in dets].index("bed")]
    inst = env.privileged.render().instance_ids
    assert (inst[bed_mask] == bed.id).all() and bed_mask.sum() > 50
    emb = SimEmbedder(env.privileged, text)
    f = emb.embed_regions(frame, [bed_mask])[0]
    assert f @ text.encode(["bed"])[0] > 0.99
    # strips: the one that shows most of the bed is the most bed-like, and each strip is
    # a view of its own (all of them equal the whole view's embedding when cut into one)
    strips = emb.embed_strips(frame, 3)
    assert strips.shape == (3, emb.dim)
    cols = np.nonzero(inst == bed.id)[1]
    most = int(np.bincount(np.minimum(cols * 3 // inst.shape[1], 2), minlength=3).argmax())
    s_bed = strips @ text.encode(["bed"])[0]
    assert int(s_bed.argmax()) == most
    assert np.allclose(emb.embed_strips(frame, 1)[0], emb.embed_frame(frame), atol=1e-6)
    # free text grounds to categories; noise is seeded
    grounded = clean.grounded_categories("a place to sleep")
    assert (
        "bed" in grounded
        and "toilet" not in grounded
        and clean.grounded_categories("bed") == ["bed"]
    )
    a = SimSemanticDetector(env.privileged, text, seed=3).detect(frame, ["bed"])
    b = SimSemanticDetector(env.privileged, text, seed=3).detect(frame, ["bed"])
    assert [(d.label, d.score, d.box_xyxy) for d in a] == [
        (d.label, d.score, d.box_xyxy) for d in b
    ]
    env.act(Action.TURN_LEFT)
    with pytest.raises(ValueError, match="frame 0"):
        clean.detect(frame, ["bed"])


# preset -> diagnosis, run as a strict xfail. Empty: rgb-nearest-frontier's (the goal flipped
# between two objects of one bed until both failed verification) was fixed by goal
# hysteresis and by same-label boxes vouching for an object in view
_KNOWN_SMOKE_FAILURES: dict[str, str] = {}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=_KNOWN_SMOKE_FAILURES[n]))
        if n in _KNOWN_SMOKE_FAILURES
        else n
        for n in PRESETS
    ],
)
def test_one_episode_per_preset(
    world: SimWorld,
    text: MiniLMTextEncoder,
    name: str,
    tiny_preset: Callable[[Preset], Preset],
) -> None:
    preset = get_preset(name)
    models = isinstance(preset.perception, ModelPerceptionConfig)
    if models:
        # the plumbing with tiny random models (their detections are meaningless)
        preset = tiny_preset(preset)
    env = SimEnv(world, seed=0)
    env.reset(easy_start(world, "bed"))
    if preset.needs_ground_truth:
        for absent in (None, "unicorn"):  # no goal, or none in the scene: no truth to read
            with pytest.raises(ValueError, match="evaluation bound"):
                build_sim_navigator(preset, env, text, goal_category=absent)
    nav = build_sim_navigator(preset, env, text, goal_category="bed")
    if preset.needs_ground_truth:
        # regression: the dry run deep-copies the planner, and with it the truth's world
        assert nav.preview("bed").mode in ("explore", "goal", "verify")
        nav.reset()
    events = []
    nav.subscribe(events.append)
    rgb = preset.geometry == GeometryKind.RGB
    # monocular depth needs a baseline: an RGB start looks around, then steps forward
    steps = (20 if rgb else 12) if models else 150
    res = nav.find("bed", max_steps=steps)
    assert 1 <= res.steps <= steps and len(events) == res.steps
    assert res.path_length_m >= 0 and all(t >= 0 for t in res.agent_step_ms)
    if models:
        # perception ran on keyframes only and fed the object map and the keyframe memory
        assert 1 <= len(nav.memory) < res.steps + 1
        assert len(nav.objects) > 0
        assert all(o.feature.shape == (16,) for o in nav.objects)
        assert all(kf.embedding.shape == (16,) for kf in nav.memory)
    elif name == "rgb-dead-reckoning":
        # the tracking ablation: the run works, success is not expected of it
        assert nav.grids is not None and nav.grids.explored_area_m2() > 1.0
    elif name != "random":
        assert res.found and res.reason == StopReason.REACHED and res.object is not None
        assert res.object.label == "bed"
        # ground truth agrees: stopped within success distance of a view point
        st = env.privileged.state
        assert world.geodesic_to_goal("bed", st.x_m, st.y_m) < 0.1
        img = render_nav_map(nav.grids, nav.trajectory, list(nav.objects), events[-1].target_xy)
        assert max(img.shape[:2]) <= MAX_SIDE_PX and img.dtype == np.uint8
        assert nav._value is not None
        vimg = render_value_map(nav.grids, nav._value.values(list(nav.objects)), nav.trajectory)
        assert max(vimg.shape[:2]) <= MAX_SIDE_PX


def test_go_to_point_and_object(world: SimWorld, text: MiniLMTextEncoder) -> None:
    start = easy_start(world, "bed")
    env = SimEnv(world, seed=0)
    env.reset(start)
    nav = build_sim_navigator(get_preset("privileged"), env, text)
    res = nav.find("bed", 120)
    assert res.found and res.object is not None
    with pytest.raises(ValueError, match="no mapped object with id 999"):
        nav.go_to(999)
    with pytest.raises(ValueError, match="must not be empty"):
        nav.find("  ")
    x, y = start.x_m, start.y_m
    # regression: collision marks ringing the robot (bumps at a narrow doorway) closed every
    # way out and ended the call; boxed in, the robot clears them and goes on
    g, p = nav.grids, nav.pose
    assert g is not None and p is not None
    reach = nav.local.reach_field(g, p)
    away = g.to_world(*np.unravel_index(np.argmin(np.abs(reach - 1.5)), g.shape))
    r, c = g.to_cell(p.x_m, p.y_m)
    ring = np.zeros(g.shape, np.uint8)
    cv2.circle(ring, (c, r), 7, 1, 1)
    g.blocked |= ring.astype(bool)
    g.visited &= ~ring.astype(bool)  # marks where the robot has never been
    g.version += 1
    assert nav.go_to(away, 150).reason == StopReason.REACHED
    assert not g.blocked[ring.astype(bool)].all()
    back = nav.go_to((x, y), 150)
    assert back.reason == StopReason.REACHED
    st = env.privileged.state
    assert math.hypot(st.x_m - x, st.y_m - y) < 0.4
    again = nav.go_to(res.object.id, 150)
    assert (
        again.reason == StopReason.REACHED
        and again.object is not None
        and again.object.id == res.object.id
    )


def test_a_second_bump_in_a_row_marks_the_front_arc(text: MiniLMTextEncoder) -> None:
    """A first blocked forward move marks one cell ahead (a clipped edge: marking the whole
    arc sent the robot round a corner it had only touched); a second in a row marks the
    front of the body over blocked_arc_deg."""
    world = SimWorld(box_room_scene((1.2, 1.2, 2.5)), SimConfig(camera=CameraConfig(160, 120)))
    env = SimEnv(world, seed=0)
    env.reset(AgentState(0.3, 0.6, math.pi))  # facing the wall at x = 0, 0.12 m off the body
    nav = build_sim_navigator(
        tuned(get_preset("privileged"), "settings", blocked_arc_deg=90.0), env, text
    )
    nav.look()
    assert nav.grids is not None
    counts = []
    for _ in range(2):
        env.act(Action.MOVE_FORWARD)
        nav._last_action = Action.MOVE_FORWARD  # as the loop does after acting
        nav._observe()
        counts.append(int(nav.grids.blocked.sum()))
    assert env.privileged.last_collided
    assert counts[0] == 1 and counts[1] >= 6  # the arc: 0.36 m of the body's front


def test_three_bumps_in_a_row_end_the_retrace(text: MiniLMTextEncoder) -> None:
    """Regression (seed-103-0-004, seed-8-0-003, `rgb`): retracing the path walked, which
    ignores collision marks, the robot pushed into a kitchen counter twelve times without
    moving (every bump that the retrace allows). Three in a row where it stands end it."""
    world = SimWorld(box_room_scene((1.2, 1.2, 2.5)), SimConfig(camera=CameraConfig(160, 120)))
    env = SimEnv(world, seed=0)
    env.reset(AgentState(0.3, 0.6, math.pi))  # facing the wall at x = 0, 0.12 m off the body
    nav = build_sim_navigator(get_preset("privileged"), env, text)
    nav.look()
    nav._retrace = True  # as _loosen_map sets it when nothing else is reachable
    limit = nav.config.settings.retrace_max_bumps
    assert limit > 3
    retracing = []
    for _ in range(3):
        env.act(Action.MOVE_FORWARD)
        nav._last_action = Action.MOVE_FORWARD  # as the loop does after acting
        nav._observe()
        retracing.append(nav._retrace_bumps < limit)
    assert env.privileged.collisions == 3
    assert retracing == [True, True, False]


@pytest.mark.parametrize("stuck_min_hits", [(), (10,)])
def test_a_robot_boxed_in_by_weak_depth_hits_plans_on_stronger_evidence(
    world: SimWorld, text: MiniLMTextEncoder, stuck_min_hits: tuple[int, ...]
) -> None:
    """Monocular depth noise (a few points per cell), inflated by the body radius, closed
    every way out of a room and find() gave up (not_found, with frontiers in sight). Now it
    plans on a map that takes stuck_min_hits points per depth obstacle and goes on."""
    env = SimEnv(world, seed=0)
    env.reset(easy_start(world, "bed"))
    nav = build_sim_navigator(
        tuned(get_preset("privileged"), "settings", stuck_min_hits=stuck_min_hits), env, text
    )
    nav.look()
    g, p = nav.grids, nav.pose
    assert g is not None and p is not None
    r, c = g.to_cell(p.x_m, p.y_m)
    ring = np.zeros(g.shape, np.uint8)
    cv2.circle(ring, (c, r), 12, 1, 2)  # 0.6 m round the robot, 3 points a cell
    g.obstacle_hits[ring.astype(bool)] += 3
    g.version += 1
    x0, y0 = env.privileged.state.x_m, env.privileged.state.y_m
    res = nav.find("toilet", 60)
    st = env.privileged.state
    moved = math.hypot(st.x_m - x0, st.y_m - y0)
    if not stuck_min_hits:
        assert res.reason == StopReason.NOT_FOUND and moved < 0.5
    else:
        assert res.reason != StopReason.NOT_FOUND and moved > 0.8
        assert (g.obstacle_hits[ring.astype(bool)] >= 3).all()  # the map itself is unchanged


@pytest.mark.parametrize("retrace_max_bumps", [0, 12])
def test_a_robot_whose_way_out_only_its_own_path_passes_retraces_it(
    world: SimWorld, text: MiniLMTextEncoder, retrace_max_bumps: int
) -> None:
    """Regression (seed-8-0-003, seed-103-0-004, `rgb`): depth obstacles closed every way
    out of a pocket but the one the robot came in by, where collision marks cut the path
    it walked; find() gave up with half its steps left. Now it retraces that path, marks
    or not, and goes on."""
    env = SimEnv(world, seed=0)
    env.reset(easy_start(world, "bed"))
    nav = build_sim_navigator(
        # marks that stay (bumps that mark afresh, in the episodes): cleared, the path
        # walked is open anyway
        tuned(
            get_preset("privileged"),
            "settings",
            retrace_max_bumps=retrace_max_bumps,
            max_mark_clears=0,
        ),
        env,
        text,
    )
    nav.look()
    g, p = nav.grids, nav.pose
    assert g is not None and p is not None
    x0, y0 = p.x_m, p.y_m
    # walk out 1.2 m along a diagonal in straight sight, and back
    reach = nav.local.reach_field(g, p)
    r, c = g.to_cell(x0, y0)
    rr, cc = np.nonzero(np.abs(reach - 1.2) < 0.03)
    dr, dc = np.abs(rr - r), np.abs(cc - c)
    diag = (np.minimum(dr, dc) > 0.6 * np.maximum(dr, dc)) & (
        np.hypot(dr, dc) * g.config.resolution_m > 1.15
    )
    assert diag.any()
    out = g.to_world(int(rr[diag][0]), int(cc[diag][0]))
    assert nav.go_to(out, 40).reason == StopReason.REACHED
    assert nav.go_to((x0, y0), 40).reason == StopReason.REACHED
    p = nav.pose
    assert p is not None
    r, c = g.to_cell(p.x_m, p.y_m)
    ring = np.zeros(g.shape, np.uint8)
    cv2.circle(ring, (c, r), 12, 1, 3)  # 0.6 m round the robot
    wall = ring.astype(bool)
    g.obstacle_hits[wall] += 50
    g.blocked |= wall & g.visited  # the frame clipped on the way in
    g.version += 1
    st0 = env.privileged.state
    res = nav.find("toilet", 60)
    st = env.privileged.state
    moved = math.hypot(st.x_m - st0.x_m, st.y_m - st0.y_m)
    if not retrace_max_bumps:
        assert res.reason == StopReason.NOT_FOUND and moved < 0.5
    else:
        assert res.reason != StopReason.NOT_FOUND and moved > 0.8


def test_eval_runner_report_fields() -> None:
    rep = run_eval(
        EvalConfig(
            "privileged", scenes=1, episodes_per_scene=1, seed=5, max_steps=15, width=80, height=60
        )
    )
    for k in (
        "sr",
        "spl",
        "soft_spl",
        "dtg",
        "mean_steps",
        "collisions_mean",
        "step_ms_median",
        "step_ms_p90",
        "peak_rss_mb",
        "episodes",
        "preset",
        "seed",
        "commit",
        "records",
    ):
        assert k in rep
    assert rep["episodes"] == 1 and len(rep["records"]) == 1  # type: ignore[arg-type]
    assert "privileged" in format_table([rep])
    with pytest.raises(ValueError, match="unknown preset"):
        run_eval(EvalConfig("nope"))
    # the oracle's truth is in the world frame, which only true poses share
    oracle = get_preset("privileged-oracle-frontier")
    with pytest.raises(ValueError, match="needs true poses"):
        replace(oracle, geometry=GeometryKind.RGB)


def test_parallax_moves_turn_away_from_a_wall(text: MiniLMTextEncoder) -> None:
    """Regression: with nothing mapped (an RGB-only start) the robot steps forward for a
    baseline; facing a wall, it turned left on every remaining parallax move and then gave up
    (not_found after 18 steps). Now it turns 90 degrees away and steps again."""
    # a 1.2 m room: whichever way the look-around leaves it facing, a wall is a step or two away
    world = SimWorld(box_room_scene((1.2, 1.2, 2.5)), SimConfig(camera=CameraConfig(160, 120)))
    env = SimEnv(world, seed=0)
    env.reset(AgentState(0.6, 0.6, 0.0))
    # as if nothing mapped
    preset = tuned(get_preset("privileged"), "settings", parallax_area_m2=1e6)
    settings = preset.navigator.settings
    nav = build_sim_navigator(preset, env, text)
    acts: list[Action] = []
    nav.subscribe(lambda e: acts.append(e.action) if e.mode == "parallax" else None)
    nav.find("bed", 60)  # the closed room has nothing to go to: scan, then parallax moves
    turns_in_row = max(
        len(run) for run in "".join("t" if a == Action.TURN_LEFT else "f" for a in acts).split("f")
    )
    assert acts.count(Action.MOVE_FORWARD) == settings.parallax_moves
    assert turns_in_row <= 3
    st = env.privileged.state
    assert math.hypot(st.x_m - 0.6, st.y_m - 0.6) > 0.15


@pytest.mark.parametrize("label", ["bed", "chair"])
def test_an_rgb_start_maps_what_it_sees_by_its_floor_contact(
    world: SimWorld, text: MiniLMTextEncoder, label: str
) -> None:
    """An RGB-only robot has no depth on its first frames (no baseline yet): a detection is
    stood on the floor where it touches it, near the true object; with the prior off the
    object stays unmapped."""
    obj = world.scene.objects_of(label)[0]
    start = look_at_object(world, obj, 2.4, 3.5)
    assert start is not None
    start = replace(start, pitch_rad=0.0)  # the robot starts level
    preset = get_preset("rgb")
    assert preset.navigator.contact.enabled
    for enabled in (True, False):
        env = SimEnv(world, seed=0)
        env.reset(start)
        nav = build_sim_navigator(tuned(preset, "contact", enabled=enabled), env, text, seed=0)
        nav.look()
        assert nav.last_estimate is not None and nav.last_estimate.point_map is None
        found = [o for o in nav.objects if o.label == label]
        if not enabled:
            assert not found
            continue
        assert found and found[0].contact_range_m is not None
        # callers are told the position is a floor-contact estimate
        assert ObjectSummary.of(found[0]).contact_range_m == found[0].contact_range_m
        # the map frame starts at the robot: move the true object into it
        c, s = math.cos(start.yaw_rad), math.sin(start.yaw_rad)
        dx, dy = obj.center[0] - start.x_m, obj.center[1] - start.y_m
        lo, hi = obj.bbox_min[:2], obj.bbox_max[:2]
        pts = found[0].points[:, :2]
        world_xy = np.c_[
            start.x_m + c * pts[:, 0] - s * pts[:, 1], start.y_m + s * pts[:, 0] + c * pts[:, 1]
        ]
        # the slab stands at the object's near face: within 0.3 m of its footprint
        gap = np.maximum(np.maximum(lo - world_xy, world_xy - hi), 0.0)
        assert float(np.median(np.hypot(gap[:, 0], gap[:, 1]))) < 0.3
        assert math.hypot(dx, dy) > 1.0


def _level_view_of_bed(world: SimWorld) -> tuple[SceneObject, AgentState]:
    """The world's first bed and a level start 2.4-3.5 m from it that sees it."""
    bed = world.scene.objects_of("bed")[0]
    start = look_at_object(world, bed, 2.4, 3.5)
    assert start is not None
    return bed, replace(start, pitch_rad=0.0)


def _gap_m(obj: SceneObject, env: SimEnv) -> float:
    """Distance (meters) from the robot's true position to the object's footprint box."""
    st = env.privileged.state
    lo, hi = obj.bbox_min[:2], obj.bbox_max[:2]
    xy = np.array([st.x_m, st.y_m])
    return float(np.hypot(*np.maximum(np.maximum(lo - xy, xy - hi), 0.0)))


def test_an_rgb_robot_closes_in_when_the_foot_is_farther_than_the_map(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    """Monocular depth that bled in front of an object makes the map put it too near, and
    the robot stopped short (a bed 0.3-0.9 m beyond reach). Arrived by the map, it now looks
    down at the object's floor contact and steps up to it."""
    bed, start = _level_view_of_bed(world)

    gaps = {}
    preset = get_preset("rgb")
    for enabled in (True, False):
        env = SimEnv(world, seed=0)
        env.reset(start)
        on = build_sim_navigator(preset, env, text, seed=0)
        on.look()  # the bed, stood on the floor by its contact
        (obj,) = [o for o in on.objects if o.label == "bed"]
        # depth bled 1 m towards the robot: the object's points reach out in front of it
        toward = -np.r_[obj.center[:2] / np.linalg.norm(obj.center[:2]), 0.0]
        smeared = np.vstack([obj.points, obj.points + 1.0 * toward])
        on.objects.update([ObjectObservation("bed", 0.9, smeared, obj.feature.copy())], on.steps)
        assert obj.contact_range_m is None  # depth-backed now
        if not enabled:
            on.arrival.contact = replace(on.arrival.contact, enabled=False)
        res = on.go_to(obj.id, 40)
        assert res.reason == StopReason.REACHED
        gaps[enabled] = _gap_m(bed, env)
    assert gaps[True] < gaps[False] - 0.2, gaps


def test_go_to_an_object_approaches_closer_when_its_foot_did_not_confirm(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    """Regression: go_to(object) on an RGB preset built its goal at approach_m (0.8 m) with
    no second stage, so an arrival that its foot did not confirm stopped 0.8 m away; find()
    went on to approach_closer_m. Both now take the planner's approach distance."""
    _, start = _level_view_of_bed(world)
    preset = get_preset("rgb")
    stops = {}
    for closer in (0.45, None):  # nearer than rgb's 0.6 m: one step more from here
        env = SimEnv(world, seed=0)
        env.reset(start)
        nav = build_sim_navigator(preset, env, text, seed=0)
        # no looks at the foot: every arrival goes unconfirmed
        nav.arrival.contact = replace(nav.arrival.contact, max_close_rounds=0)
        nav.planner.config = replace(nav.planner.config, approach_closer_m=closer)
        nav.look()
        (obj,) = [o for o in nav.objects if o.label == "bed"]
        res = nav.go_to(obj.id, 60)
        assert res.reason == StopReason.REACHED and res.distance_m is not None
        stops[closer] = res.distance_m
    assert stops[0.45] < stops[None] - 0.15, stops


@pytest.mark.parametrize("tilted_turns", [0, 11])
def test_an_rgb_start_looks_round_level_then_tilted_down(
    world: SimWorld, text: MiniLMTextEncoder, tilted_turns: int
) -> None:
    """A level camera sees no floor within about 1.4 m, so the level look round left a
    ring of unknown round the start (its frontiers held the robot there, and a small
    room's walls stayed off the map until it bumped into them). The `rgb` preset now looks
    round a second time tilted down and sets off exploring so: the ring is mapped."""
    env = SimEnv(world, seed=0)
    env.reset(AgentState(1.2, 2.2, 0.3))  # the kitchen's middle; the bed is elsewhere
    preset = tuned(get_preset("rgb"), "settings", initial_floor_scan_turns=tilted_turns)
    if not tilted_turns:  # and the exploring level, as before
        preset = tuned(preset, "settings", explore_pitch_rad=0.0)
    nav = build_sim_navigator(preset, env, text)
    acts: list[Action] = []
    rings: list[float] = []

    def ring_seen() -> float:
        g = nav.grids
        assert g is not None
        rr, cc = np.mgrid[0 : g.shape[0], 0 : g.shape[1]]
        r0, c0 = g.to_cell(0.0, 0.0)  # the start
        d_m = np.hypot(rr - r0, cc - c0) * g.config.resolution_m
        return float(g.free[(d_m > 0.3) & (d_m < 1.0)].mean())

    def on(e: StepEvent) -> None:
        acts.append(e.action)
        if e.action == Action.TURN_LEFT or e.action == Action.LOOK_DOWN:
            rings.append(ring_seen())

    nav.subscribe(on)
    looks = 11 + (1 + tilted_turns if tilted_turns else 0)
    nav.find("bed", looks + 1)
    tilted = [Action.LOOK_DOWN] + [Action.TURN_LEFT] * tilted_turns if tilted_turns else []
    assert acts[:looks] == [Action.TURN_LEFT] * 11 + tilted
    if tilted_turns:
        assert acts[looks] not in (Action.LOOK_UP, Action.LOOK_DOWN)  # explores tilted
        assert rings[10] < 0.5 and rings[-1] > rings[10] + 0.2  # here 0.44 -> 0.71
    else:
        assert acts[looks] != Action.LOOK_DOWN
        assert rings[-1] < 0.5


@pytest.mark.parametrize("explore_pitch_deg", [-30.0, 0.0])
def test_an_rgb_robot_explores_looking_down_and_levels_for_its_goal(
    world: SimWorld,
    text: MiniLMTextEncoder,
    explore_pitch_deg: float,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Driving level, the floor scan sees no floor within 1.43 m, so what the robot drives
    toward is mapped only if it was seen from farther away, and pose drift or a turn
    leaves it out: most bumps came from there. The `rgb` preset explores looking down 30
    degrees (the floor from 0.47 m to the horizon) and levels for an object it goes to.
    (Whether one start finds its goal sooner either way turns on every detail of the
    path; the eval's 100 episodes measure that, see docs/measurements.md, session 41.)"""
    env = SimEnv(world, seed=0)
    env.reset(AgentState(1.2, 2.2, 0.3))  # the kitchen's middle; the bed is elsewhere
    preset = tuned(get_preset("rgb"), "settings", explore_pitch_rad=math.radians(explore_pitch_deg))
    nav = build_sim_navigator(preset, env, text)
    moves: dict[str, set[int]] = {}
    truth = env.privileged
    nearest: dict[int, list[float]] = {}  # camera pitch (degrees) -> each scan's nearest floor
    integrate = OccupancyGrids.integrate_floor_scan

    def record(self: OccupancyGrids, scan: FloorScan) -> None:
        if scan.valid.any():
            d = np.linalg.norm(scan.end_xy[scan.valid] - np.asarray(scan.cam_xy), axis=1)
            pitch = round(math.degrees(truth.state.pitch_rad))
            nearest.setdefault(pitch, []).append(float(d.min()))
        integrate(self, scan)

    monkeypatch.setattr(OccupancyGrids, "integrate_floor_scan", record)

    def on(e: StepEvent) -> None:
        if e.action == Action.MOVE_FORWARD:
            moves.setdefault(e.mode, set()).add(round(math.degrees(truth.state.pitch_rad)))

    nav.subscribe(on)
    nav.find("bed", 300)
    assert moves["explore"] == {round(explore_pitch_deg)}
    assert moves["goal"] == {0}  # both get to the bed's approach within 300 steps
    # the shortest free ray of any scan: level, no floor shows nearer than 1.43 m; looking
    # down 30 degrees (both look round so at the start) it shows from 0.47 m
    assert min(nearest[0]) > 1.4
    assert min(nearest[-30]) < 0.6
