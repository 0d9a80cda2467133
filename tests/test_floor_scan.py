"""The floor scan: free floor and obstacles' feet from a floor mask (mapping/floor_scan.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.scene import Scene
from ranger.geometry.base import GeometryEstimate, PointMap
from ranger.geometry.privileged import PrivilegedGeometry
from ranger.mapping.floor_scan import FloorScan, FloorScanConfig, floor_scan
from ranger.mapping.grids import GridConfig, OccupancyGrids
from ranger.navigator import Navigator
from ranger.perception.sim_sensor import (
    SimEmbedder,
    SimFloorNoise,
    SimFloorSegmenter,
    SimMaskSegmenter,
    SimPerceptionConfig,
    SimSemanticDetector,
)
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_sim_navigator, get_preset
from tests.helpers import easy_start, tuned

H_CAM = 0.9


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


INTR = CameraIntrinsics.from_hfov(320, 240, 90.0)


def wall_mask(wall_x_m: float, intr: CameraIntrinsics = INTR) -> np.ndarray:
    """Floor pixels of a level camera at H_CAM looking along +x at a wall x = wall_x_m."""
    v = np.arange(intr.height)[:, None] + 0.5
    u = np.arange(intr.width)[None, :] + 0.5
    below = np.maximum(v - intr.cy, 1e-9)
    forward = H_CAM * intr.fy / below  # the floor point's distance along the optical axis
    return np.broadcast_to((v > intr.cy) & (forward < wall_x_m), (intr.height, intr.width)) & (
        u >= 0
    )


def level_pose(x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    return AgentState(x, y, yaw).T_world_cam(H_CAM)


@pytest.mark.parametrize("wall_x_m", [1.6, 2.0, 2.6])
def test_a_wall_ends_every_ray_at_its_foot(wall_x_m: float) -> None:
    scan = floor_scan(wall_mask(wall_x_m), INTR, level_pose(), 0.0, FloorScanConfig())
    assert scan.valid.all() and scan.hit.all()
    # every end lies on the wall's foot, within the pixel's footprint there
    tol = wall_x_m**2 / (H_CAM * INTR.fy) + 0.01
    assert np.abs(scan.end_xy[:, 0] - wall_x_m).max() < tol
    assert scan.end_xy[:, 1].min() < -0.8 * wall_x_m and scan.end_xy[:, 1].max() > 0.8 * wall_x_m


def test_the_scan_turns_with_the_camera() -> None:
    yaw = math.radians(60)
    scan = floor_scan(wall_mask(2.0), INTR, level_pose(1.0, -1.0, yaw), 0.0, FloorScanConfig())
    d = scan.end_xy - np.array([1.0, -1.0])
    along = d @ np.array([math.cos(yaw), math.sin(yaw)])
    assert np.abs(along - 2.0).max() < 2.0**2 / (H_CAM * INTR.fy) + 0.01


def test_unseen_feet_and_open_floor() -> None:
    mask = wall_mask(2.0).copy()
    mask[-1, :100] = False  # something right in front of the camera: its foot is unseen
    mask[:, 200:] = (np.arange(INTR.height) > INTR.cy)[:, None]  # floor up to the horizon
    cfg = FloorScanConfig(max_range_m=4.0)
    scan = floor_scan(mask, INTR, level_pose(), 0.0, cfg)
    cols = np.arange(cfg.column_stride_px // 2, INTR.width, cfg.column_stride_px)
    assert not scan.valid[cols < 100].any()
    open_ = cols >= 200
    assert scan.valid[open_].all() and not scan.hit[open_].any()
    rng = np.linalg.norm(scan.end_xy[open_], axis=1)
    np.testing.assert_allclose(rng, cfg.max_range_m, atol=1e-6)
    # a mask at another resolution is sampled at the camera's
    half = floor_scan(wall_mask(2.0)[::2, ::2], INTR, level_pose(), 0.0, cfg)
    assert half.hit.all() and np.abs(half.end_xy[:, 0] - 2.0).max() < 0.1


def _grid() -> OccupancyGrids:
    return OccupancyGrids(GridConfig(), (0.0, 0.0))


def test_the_grid_maps_free_floor_and_the_wall() -> None:
    g = _grid()
    scan = floor_scan(wall_mask(2.0), INTR, level_pose(), 0.0, FloorScanConfig())
    g.integrate_floor_scan(scan)
    assert not g.obstacle.any()  # one scan is not enough (floor_min_hits)
    g.integrate_floor_scan(scan)
    ob = g.obstacle
    rr, cc = np.nonzero(ob)
    xy = g.cells_to_world(np.stack([rr, cc], 1))
    assert len(xy) > 20 and np.abs(xy[:, 0] - 2.0).max() < 0.1
    assert g.free[g.to_cell(1.0, 0.0)] and g.free[g.to_cell(1.85, 0.0)]
    assert not g.explored[g.to_cell(2.5, 0.0)]  # behind the wall stays unknown


def test_frames_that_saw_floor_outvote_a_boundary_error() -> None:
    g = _grid()
    wrong = floor_scan(wall_mask(1.5), INTR, level_pose(), 0.0, FloorScanConfig())
    right = floor_scan(wall_mask(2.5), INTR, level_pose(), 0.0, FloorScanConfig())
    for _ in range(2):
        g.integrate_floor_scan(wrong)
    assert g.obstacle[g.to_cell(1.5, 0.0)]
    for _ in range(4):
        g.integrate_floor_scan(right)
    assert g.obstacle[g.to_cell(1.5, 0.0)]  # 2 ends against 4 passes: still half
    g.integrate_floor_scan(right)
    assert not g.obstacle[g.to_cell(1.5, 0.0)]
    r, c = g.to_cell(2.5, 0.0)
    assert g.obstacle[r - 2 : r + 3, c - 2 : c + 3].any()


def _depth_points(world_xyz: np.ndarray) -> GeometryEstimate:
    """A frame of the level camera at the origin whose trusted points are these world points."""
    T = level_pose()
    pc = (world_xyz - T[:3, 3]) @ T[:3, :3]  # world -> camera: R^T (p - t)
    pm = PointMap(pc[None].astype(np.float32), np.full((1, len(pc)), 3.0, np.float32), 1)
    return GeometryEstimate(0, T, False, pm, 0.0)


@pytest.mark.parametrize("veto", [None, 0.5])
def test_floor_scans_veto_stray_depth_points_on_open_floor(veto: float | None) -> None:
    g = OccupancyGrids(GridConfig(min_hits=3, floor_veto=veto), (0.0, 0.0))
    scan = floor_scan(wall_mask(2.5), INTR, level_pose(), 0.0, FloorScanConfig())
    for _ in range(10):
        g.integrate_floor_scan(scan)
    stray = np.array([[1.5, 0.0, 0.3]])  # a wall's depth underestimated: 3 points in 3 frames
    for _ in range(3):
        g.integrate(_depth_points(stray))
    # a table top the scans see the floor under: many points in one frame
    top = np.stack([np.full(12, 1.0), np.full(12, 0.5), np.linspace(0.7, 0.74, 12)], 1)
    g.integrate(_depth_points(top))
    assert g.floor_passes[g.to_cell(1.5, 0.0)] == 10 and g.floor_passes[g.to_cell(1.0, 0.5)] == 10
    assert g.obstacle[g.to_cell(1.5, 0.0)] == (veto is None)
    assert g.obstacle[g.to_cell(1.0, 0.5)]
    r, c = g.to_cell(2.5, 0.0)
    assert g.obstacle[r - 2 : r + 3, c - 2 : c + 3].any()  # the wall's foot


def test_depth_inside_a_detection_is_not_outvoted_by_the_floor_under_it() -> None:
    """A table's top, over floor that the scans see between its legs, gets a point now and
    then (3 in 3 frames): outvoted as a stray, unless the points fell inside a detection's
    mask (GridConfig.detected_depth_votes, on in the floor-scan presets)."""
    assert get_preset("rgb").navigator.grid.detected_depth_votes
    assert not get_preset("privileged").navigator.grid.detected_depth_votes
    top = np.array([[1.0, 0.5, 0.72]])
    for detected in (False, True):
        cfg = GridConfig(min_hits=3, floor_veto=0.5, detected_depth_votes=detected)
        g = OccupancyGrids(cfg, (0.0, 0.0))
        scan = floor_scan(wall_mask(2.5), INTR, level_pose(), 0.0, FloorScanConfig())
        for _ in range(10):
            g.integrate_floor_scan(scan)
        for _ in range(3):
            g.integrate(_depth_points(top))
            g.add_detected(top, (0.0, 0.0), 0.0)
        assert g.floor_passes[g.to_cell(1.0, 0.5)] == 10
        assert g.obstacle[g.to_cell(1.0, 0.5)] == detected
    # a detection's points on the floor, or beyond the depth range, are not counted
    low, far = np.array([[1.5, -0.5, 0.05]]), np.array([[5.5, 0.0, 0.5]])
    for _ in range(3):
        g.add_detected(np.vstack([low, far]), (0.0, 0.0), 0.0)
    assert g.detected_hits[g.to_cell(1.5, -0.5)] == 0 and g.detected_hits[g.to_cell(5.5, 0.0)] == 0
    assert g.detected_hits[g.to_cell(1.0, 0.5)] == 3


def test_where_the_robot_stands_is_no_obstacle() -> None:
    g = _grid()
    scan = FloorScan(
        (0.0, 0.0), np.array([[0.5, 0.0], [0.5, 0.05]]), np.ones(2, bool), np.ones(2, bool)
    )
    for _ in range(3):
        g.integrate_floor_scan(scan)
    assert g.obstacle[g.to_cell(0.5, 0.0)]
    g.mark_footprint(0.5, 0.0, 0.18)
    assert not g.obstacle[g.to_cell(0.5, 0.0)]


def test_sim_floor_segmenter_noise(small_world: SimWorld) -> None:
    env = SimEnv(small_world, seed=0)
    env.reset(easy_start(small_world, "bed"))
    frame = env.observe()
    exact = SimFloorSegmenter(env.privileged, SimFloorNoise(0.0, 0.1, 0.0), seed=0)
    truth = exact.segment_floor(frame)
    assert truth.shape == (frame.height, frame.width) and truth.any() and not truth.all()
    assert not truth[: frame.height // 3].any()  # a level camera sees no floor up there
    noisy = [
        SimFloorSegmenter(env.privileged, SimFloorNoise(3.0, 0.1, 1.0), seed=s).segment_floor(frame)
        for s in (1, 1, 2)
    ]
    np.testing.assert_array_equal(noisy[0], noisy[1])  # seeded
    assert (noisy[0] != noisy[2]).any()
    # the dropout band (probability 1 here) has no floor, the rest moves by a few pixels
    empty = ~noisy[0].any(axis=0)
    assert empty.sum() >= int(0.15 * frame.width)
    keep = ~empty & truth.any(axis=0)
    diff = np.abs(noisy[0][:, keep].sum(axis=0) - truth[:, keep].sum(axis=0))
    assert diff.max() <= 4 * 3.0 * frame.height / 480 + 1


def test_floor_scan_needs_a_floor_segmenter(small_world: SimWorld, text: MiniLMTextEncoder) -> None:
    env = SimEnv(small_world, seed=0)
    env.reset(easy_start(small_world, "bed"))
    cfg = get_preset("rgb").navigator
    assert cfg.floor_scan.enabled
    args = (
        env,
        PrivilegedGeometry(env.privileged, env.intrinsics),
        SimSemanticDetector(env.privileged, text, SimPerceptionConfig().noise),
        SimMaskSegmenter(env.privileged),
        SimEmbedder(env.privileged, text),
        cfg,
    )
    with pytest.raises(ValueError, match="floor segmenter"):
        Navigator(*args)
    Navigator(*args[:-1], replace(cfg, floor_scan=FloorScanConfig(enabled=False)))
    assert not get_preset("paper-rgb").navigator.floor_scan.enabled  # models have none yet


def test_an_rgb_start_maps_the_walls_round_it(small_scene: Scene, text: MiniLMTextEncoder) -> None:
    """Turning in place gives monocular depth no baseline: with the floor scan, one turn
    round maps walls where they are; without it the map stays (nearly) empty."""
    small_world = SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))
    start = easy_start(small_world, "bed")
    preset = get_preset("rgb")
    counts = {}
    for enabled in (True, False):
        env = SimEnv(small_world, seed=0)
        env.reset(start)
        nav = build_sim_navigator(tuned(preset, "floor_scan", enabled=enabled), env, text, seed=0)
        actions: list[Action] = []
        nav.subscribe(lambda ev, seen=actions: seen.append(ev.action))
        nav.find("a unicorn", 11)  # nothing to find: the opening turn round
        assert set(actions) == {Action.TURN_LEFT}
        assert nav.grids is not None
        rr, cc = np.nonzero(nav.grids.obstacle)
        counts[enabled] = len(rr)
        if not enabled:
            continue
        # the map frame starts at the robot: move the cells into the world
        xy = nav.grids.cells_to_world(np.stack([rr, cc], 1))
        c, s = math.cos(start.yaw_rad), math.sin(start.yaw_rad)
        wx = start.x_m + c * xy[:, 0] - s * xy[:, 1]
        wy = start.y_m + s * xy[:, 0] + c * xy[:, 1]
        grid = small_world.navgrid
        near = 0
        for x, y in zip(wx, wy, strict=True):
            r, col = grid.to_cell(x, y)
            win = (slice(max(r - 3, 0), r + 4), slice(max(col - 3, 0), col + 4))
            near += bool((grid.occupied[win] | ~grid.floor[win]).any())
        assert near / len(wx) > 0.85  # within 0.15 m of something really there
    assert counts[True] >= 20 and counts[True] > 5 * counts[False]
