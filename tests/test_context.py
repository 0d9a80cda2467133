"""Contextual video: reading and sub-sampling, the place index, merging priors, attaching,
the effect on find, bad input (memory unchanged), and the RGB geometry without actions."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from ranger.camera import T_world_cam_from_agent
from ranger.context.access import VideoAccess
from ranger.context.place import (
    PlaceIndex,
    PlaceIndexConfig,
    frame_transform,
    planar_of,
    planar_transform,
)
from ranger.context.preview import build_prior, index_views_without_depth
from ranger.context.prior import PriorMap, absorb_grids
from ranger.context.video import VideoConfig, VideoError, open_video
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.video import TourConfig, plan_tour, write_tour_video
from ranger.geometry.base import PointMap
from ranger.geometry.rgb.slam import MonocularSlam
from ranger.mapping.grids import GridConfig, OccupancyGrids
from ranger.mapping.object_map import MappedObject, ObjectMap
from ranger.navigator import Navigator, StopReason
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import SimVideoAdapter, build_sim_navigator, get_preset
from ranger.session import RobotSession, SessionError

TOUR = TourConfig(pitch_deg=0.0, pitch_bob_deg=0.5, min_duration_s=15.0, max_duration_s=40.0)


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


@pytest.fixture(scope="module")
def world(small_scene) -> SimWorld:  # type: ignore[no-untyped-def]
    return SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))


@pytest.fixture(scope="module")
def tour(world: SimWorld, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:  # type: ignore[type-arg]
    poses = plan_tour(world, TOUR)
    path = tmp_path_factory.mktemp("videos") / "tour.mp4"
    write_tour_video(world, poses, path, TOUR.fps)
    return path, poses


def _near_end(world: SimWorld, pose, turn_rad: float = 0.6) -> AgentState:  # type: ignore[no-untyped-def]
    """A start 0.5-1 m from the tour's end, turned away from its last heading."""
    grid = world.navgrid
    rows, cols = np.nonzero(grid.navigable)
    xs, ys = grid.to_world(rows, cols)
    d = np.hypot(xs - pose.x_m, ys - pose.y_m)
    k = int(np.flatnonzero((d > 0.5) & (d < 1.0))[0])
    return AgentState(float(xs[k]), float(ys[k]), pose.yaw_rad + turn_rad)


def _navigator(
    world: SimWorld, text: MiniLMTextEncoder, start: AgentState, preset: str = "privileged"
) -> Navigator:
    env = SimEnv(world, seed=0)
    env.reset(start)
    return build_sim_navigator(get_preset(preset), env, text)


def _prior(
    world: SimWorld,
    text: MiniLMTextEncoder,
    video: Path,
    nav: Navigator,
    preset: str = "privileged",
) -> PriorMap:
    stream = open_video(video)
    inputs = SimVideoAdapter(get_preset(preset), world, text).inputs(stream)
    return build_prior(nav, stream, inputs.frames, inputs.geometry, inputs.perception)


@pytest.fixture(scope="module")
def prior(world: SimWorld, text: MiniLMTextEncoder, tour: tuple[Path, list]) -> PriorMap:  # type: ignore[type-arg]
    path, poses = tour
    return _prior(world, text, path, _navigator(world, text, _near_end(world, poses[-1])))


# -- reading -------------------------------------------------------------------------------
def _write(path: Path, frames: list[np.ndarray], fps: float = 10.0) -> None:
    fourcc = cv2.VideoWriter.fourcc(*("MJPG" if path.suffix == ".avi" else "mp4v"))
    w = cv2.VideoWriter(str(path), fourcc, fps, (frames[0].shape[1], frames[0].shape[0]))
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    w.release()


def _texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    big = cv2.resize(
        rng.integers(0, 255, (60, 120, 3), dtype=np.uint8),
        (960, 480),
        interpolation=cv2.INTER_LINEAR,
    )
    return cv2.GaussianBlur(big, (5, 5), 1.0)


def test_frames_are_kept_by_motion_not_by_stride(tmp_path: Path) -> None:
    tex = _texture()
    still = [tex[:, :320].copy() for _ in range(20)]  # 2 s of a camera at rest
    pan = [tex[:, 8 * i : 8 * i + 320].copy() for i in range(40)]  # then a steady pan
    path = tmp_path / "clip.avi"
    _write(path, still + pan)
    s = open_video(path, VideoConfig(max_gap_s=10.0))
    kept = list(s)
    assert s.frames_read == 60 and s.fps == pytest.approx(10.0)
    idx = [f.index for f in kept]
    assert sum(i < 20 for i in idx) <= 2  # the pause costs (almost) nothing
    assert sum(i >= 20 for i in idx) >= 10  # the pan keeps frames all along
    assert idx[-1] == 59  # the end is always kept
    # a folder of images reads the same way, at the assumed frame rate
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(still[:3] + pan[:10]):
        cv2.imwrite(str(folder / f"{i:04d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    s2 = open_video(folder, VideoConfig(image_folder_fps=5.0))
    assert len(list(s2)) >= 5 and s2.frames_read == 13 and s2.duration_s == pytest.approx(2.6)


def test_bad_videos_are_clear_errors(tmp_path: Path) -> None:
    frames = [_texture(i)[:, :320].copy() for i in range(30)]
    good = tmp_path / "good.avi"
    _write(good, frames)
    with pytest.raises(VideoError, match="no such file"):
        open_video(tmp_path / "missing.mp4")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(VideoError, match="not a video"):
        open_video(tmp_path / "notes.txt")
    (tmp_path / "garbage.mp4").write_bytes(b"\x00not a video at all" * 100)
    with pytest.raises(VideoError, match="cannot be opened"):
        open_video(tmp_path / "garbage.mp4")
    cut = tmp_path / "cut.avi"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 3])
    with pytest.raises(VideoError, match=r"truncated|cannot be opened"):
        list(open_video(cut))
    mp4 = tmp_path / "cut.mp4"
    _write(tmp_path / "whole.mp4", frames)
    mp4.write_bytes((tmp_path / "whole.mp4").read_bytes()[:-4000])
    with pytest.raises(VideoError, match=r"truncated|cannot be opened"):
        list(open_video(mp4))
    with pytest.raises(VideoError, match="at most 10 are accepted"):
        open_video(good, VideoConfig(max_frames=10))
    with pytest.raises(VideoError, match="at most 2 s"):
        open_video(good, VideoConfig(max_duration_s=2.0))
    (tmp_path / "empty").mkdir()
    with pytest.raises(VideoError, match="no images"):
        open_video(tmp_path / "empty")


def test_only_allowed_folders_are_read(tmp_path: Path) -> None:
    ok = tmp_path / "videos"
    ok.mkdir()
    (ok / "a.mp4").write_bytes(b"x")
    secret = tmp_path / "secret.mp4"
    secret.write_bytes(b"x")
    (ok / "link.mp4").symlink_to(secret)
    access = VideoAccess((ok,))
    assert access.resolve("a.mp4") == (ok / "a.mp4").resolve()
    for bad in (str(secret), "../secret.mp4", str(ok / "link.mp4")):
        with pytest.raises(VideoError, match="outside the folders"):
            access.resolve(bad)
    with pytest.raises(VideoError, match="reads no videos"):
        VideoAccess().resolve("a.mp4")
    # regression: a zero frame rate for folders divided by zero when a folder was opened
    with pytest.raises(ValueError, match="image_folder_fps"):
        VideoConfig(image_folder_fps=0.0)
    # regression: these escaped as RuntimeError ("preview_video failed: RuntimeError ...")
    (ok / "loop.mp4").symlink_to(ok / "loop.mp4")
    for bad in ("~no_such_user_ranger/a.mp4", "loop.mp4"):
        with pytest.raises(VideoError, match="the path cannot be resolved"):
            access.resolve(bad)


# -- place index and merging ---------------------------------------------------------------
def _view(
    world: SimWorld, x: float, y: float, yaw: float
) -> tuple[np.ndarray, np.ndarray, PointMap]:
    T = T_world_cam_from_agent(x, y, yaw, 0.0, world.config.agent.camera_height_m)
    out = world.renderer.render(T)
    intr = world.renderer.intrinsics
    rays = intr.pixel_rays().reshape(intr.height, intr.width, 3)
    d = np.where(np.isfinite(out.depth_m), out.depth_m, 0.0)
    pts = rays / rays[..., 2:3] * d[..., None]
    pm = PointMap(pts.astype(np.float32), np.where(d > 0, 3.0, 0.0).astype(np.float32), 1)
    return out.rgb, T, pm


def test_place_index_locates_a_nearby_view_and_rejects_another_place(
    world: SimWorld,
    tour: tuple[Path, list],  # type: ignore[type-arg]
) -> None:
    _, poses = tour
    h = world.config.agent.camera_height_m
    index = PlaceIndex(world.renderer.intrinsics)
    # index the tour's keyframe-like views in a frame shifted and turned from the world's
    T_index_world = planar_transform(1.5, -2.0, 0.7)
    for p in poses[:: len(poses) // 25]:
        rgb, T, pm = _view(world, p.x_m, p.y_m, p.yaw_rad)
        index.add(index.entry(rgb, T_index_world @ T, pm, h))
    found = 0
    for p in poses[5 :: len(poses) // 8]:
        rgb, T, _ = _view(world, p.x_m + 0.2, p.y_m - 0.1, p.yaw_rad + 0.15)
        pl = index.locate(rgb, h, 0.0)
        if pl is None:
            continue
        found += 1
        err = np.linalg.inv(T_index_world @ T) @ pl.T_index_cam
        assert math.hypot(err[0, 3], err[1, 3]) < 0.15
        assert abs(math.atan2(err[1, 0], err[0, 0])) < math.radians(3)
        # the frame transform from one placement is the one the index was built with
        x, y, yaw = planar_of(frame_transform(pl.T_index_cam, T))
        assert math.hypot(x - 1.5, y + 2.0) < 0.3 and abs(yaw - 0.7) < math.radians(4)
    assert found >= 4
    other = SimWorld(generate_scene(SceneConfig(seed=7, num_rooms=4)), world.config)
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(other.navgrid.navigable)
    for k in rng.choice(len(rows), 10, replace=False):
        x, y = other.navgrid.to_world(rows[k], cols[k])
        rgb, _, _ = _view(other, float(x), float(y), float(rng.uniform(-3, 3)))
        assert index.locate(rgb, h, 0.0) is None


def test_place_index_covers_by_position_and_heading(world: SimWorld) -> None:
    h = world.config.agent.camera_height_m
    index = PlaceIndex(world.renderer.intrinsics)
    rgb, T, pm = _view(world, 2.0, 2.0, 0.3)
    index.add(index.entry(rgb, T, pm, h))
    near = T_world_cam_from_agent(2.3, 2.1, 0.45, 0.0, h)
    assert index.covers(near, 0.5, math.radians(20))
    assert not index.covers(T_world_cam_from_agent(2.6, 2.0, 0.3, 0.0, h), 0.5, math.radians(20))
    turned = T_world_cam_from_agent(2.0, 2.0, 0.3 + math.radians(30), 0.0, h)
    assert not index.covers(turned, 0.5, math.radians(20))


def test_a_view_a_meter_back_is_recognised(
    world: SimWorld,
    tour: tuple[Path, list],  # type: ignore[type-arg]
) -> None:
    """A robot a meter behind where the video passed, looking the same way, is placed (the
    index's ORB has the full scale pyramid: views a meter apart differ in scale)."""
    _, poses = tour
    h = world.config.agent.camera_height_m
    index = PlaceIndex(world.renderer.intrinsics)
    found = 0
    picks = poses[len(poses) // 20 :: len(poses) // 20][:16]
    for p in picks:
        rgb, T, pm = _view(world, p.x_m, p.y_m, p.yaw_rad)
        index.add(index.entry(rgb, T, pm, h))
    for p in picks:
        back = (p.x_m - math.cos(p.yaw_rad), p.y_m - math.sin(p.yaw_rad))
        if not world.navgrid.is_navigable(*back):
            continue
        rgb, T, _ = _view(world, back[0], back[1], p.yaw_rad)
        pl = index.locate(rgb, h, 0.0)
        if pl is not None:
            err = np.linalg.inv(T) @ pl.T_index_cam
            assert math.hypot(err[0, 3], err[1, 3]) < 0.2
            assert abs(math.atan2(err[1, 0], err[0, 0])) < math.radians(3)
            found += 1
    assert found >= 6


def test_a_view_with_few_3d_points_is_placed_by_its_essential_matrix(
    world: SimWorld,
    tour: tuple[Path, list],  # type: ignore[type-arg]
) -> None:
    """An entry whose depth covers only a few of its features (a video's turn in place gets
    its depths from the map) is still placed: the essential matrix of all matches gives the
    rotation and the direction of travel, the few 3D points its length. PnP alone places
    at most one of these views."""
    _, poses = tour
    h = world.config.agent.camera_height_m
    intr = world.renderer.intrinsics
    index = PlaceIndex(intr)
    pnp_only = PlaceIndex(intr, PlaceIndexConfig(min_epipolar_matches=10**6))
    rng = np.random.default_rng(1)
    views = []
    for p in poses[len(poses) // 20 :: len(poses) // 20][:16]:
        x, y = p.x_m - 0.5 * math.cos(p.yaw_rad), p.y_m - 0.5 * math.sin(p.yaw_rad)
        if not world.navgrid.is_navigable(x, y):
            continue
        rgb, T, pm = _view(world, p.x_m, p.y_m, p.yaw_rad)
        # depth for 6% of the pixels: mostly too few matches with a 3D point for PnP
        keep = rng.random(pm.confidence.shape) < 0.06
        e = index.entry(rgb, T, replace(pm, confidence=pm.confidence * keep), h)
        index.add(e)
        pnp_only.add(e)
        views.append(_view(world, x, y, p.yaw_rad + 0.2)[:2])
    assert len(views) >= 6
    found = 0
    assert sum(pnp_only.locate(rgb, h, 0.0) is not None for rgb, _ in views) <= 1
    for rgb, T in views:
        pl = index.locate(rgb, h, 0.0)
        if pl is not None:
            found += 1
            err = np.linalg.inv(T) @ pl.T_index_cam
            assert math.hypot(err[0, 3], err[1, 3]) < 0.2
            assert abs(math.atan2(err[1, 0], err[0, 0])) < math.radians(3)
    assert found >= 4
    other = SimWorld(generate_scene(SceneConfig(seed=7, num_rooms=4)), world.config)
    rows, cols = np.nonzero(other.navgrid.navigable)
    for k in rng.choice(len(rows), 10, replace=False):
        x, y = other.navgrid.to_world(rows[k], cols[k])
        rgb, _, _ = _view(other, float(x), float(y), float(rng.uniform(-3, 3)))
        assert index.locate(rgb, h, 0.0) is None


def test_a_view_without_depth_takes_the_nearest_map_point_of_each_cell(
    world: SimWorld,
    tour: tuple[Path, list],  # type: ignore[type-arg]
) -> None:
    h = world.config.agent.camera_height_m
    index = PlaceIndex(world.renderer.intrinsics)
    p = tour[1][len(tour[1]) // 3]
    rgb, T, _ = _view(world, p.x_m, p.y_m, p.yaw_rad)
    e = index.view(rgb, T, h)
    assert len(e.features) > 50 and not np.isfinite(e.points_world).any()
    # map points every 4 px: a wall 5 m ahead, and in the right half a nearer one at 2 m
    K = index._K
    w, hh = index._track.width, index._track.height
    u, v = np.meshgrid(np.arange(2.0, w, 4.0), np.arange(2.0, hh, 4.0))
    rays = np.c_[(u.ravel() - K[0, 2]) / K[0, 0], (v.ravel() - K[1, 2]) / K[1, 1], np.ones(u.size)]
    cam = np.vstack([rays * 5.0, rays[u.ravel() >= w / 2] * 2.0])
    filled = index.with_points(e, cam @ T[:3, :3].T + T[:3, 3])
    pc = (filled.points_world - T[:3, 3]) @ T[:3, :3]
    cell = index.config.zbuffer_cell_px
    fu = e.features.uv[:, 0]
    assert np.allclose(pc[fu >= w / 2 + cell, 2], 2.0, atol=1e-6)
    assert np.allclose(pc[fu < w / 2 - cell, 2], 5.0, atol=1e-6)
    # each point lies on its feature's ray
    uv = pc[:, :2] / pc[:, 2:3] * [K[0, 0], K[1, 1]] + K[:2, 2]
    assert np.isfinite(pc[:, 2]).all()
    assert np.allclose(uv, e.features.uv, atol=1e-3)
    # one stray point in a cell is no surface
    one = index.with_points(e, (rays[:1] * 3.0) @ T[:3, :3].T + T[:3, 3])
    assert not np.isfinite(one.points_world).any()


def test_views_of_a_turn_in_place_get_their_depths_from_the_map(
    world: SimWorld,
    tour: tuple[Path, list],  # type: ignore[type-arg]
) -> None:
    """Views of a turn in place (no depth of their own) are indexed with depths from the
    points of views that had some (true depth here), the views' true depths within a few
    percent; a view the map never saw is left out."""
    _, poses = tour
    h = world.config.agent.camera_height_m
    index = PlaceIndex(world.renderer.intrinsics)
    p = poses[len(poses) // 2]
    clouds = []
    for back in (0.5, 1.0):  # the approach to the turn: views with depth, behind it
        x, y = p.x_m - back * math.cos(p.yaw_rad), p.y_m - back * math.sin(p.yaw_rad)
        _, T, pm = _view(world, x, y, p.yaw_rad)
        clouds.append(pm.confident_world_points(T)[::7])
    points = np.vstack(clouds)
    turned = [_view(world, p.x_m, p.y_m, p.yaw_rad + a) for a in (0.0, 0.3, math.pi)]
    views = [index.view(rgb, T, h) for rgb, T, _ in turned]
    assert index_views_without_depth(index, views, points) == 2  # not the view behind
    for e, (_, T, pm) in zip(index.entries, turned, strict=False):
        pc = (e.points_world - T[:3, 3]) @ T[:3, :3]
        ok = np.isfinite(pc[:, 2])
        assert ok.sum() >= index.config.min_inliers
        uv = e.features.uv[ok].astype(int)
        true = pm.points_cam[uv[:, 1], uv[:, 0], 2]
        assert float(np.median(np.abs(pc[ok, 2] - true) / true)) < 0.05


def test_a_video_is_indexed_between_its_keyframes(prior: PriorMap) -> None:
    """Keyframes follow tracking, which holds over long straight walks; the video's other
    frames join the place index when no entry is near in position and heading."""
    entries = prior.index.entries
    assert len(entries) > len(prior.keyframes)
    kf_poses = {kf.T_world_cam.tobytes() for kf in prior.keyframes}
    spacing = prior.index.config
    for k, e in enumerate(entries):
        if e.T_world_cam.tobytes() in kf_poses:
            continue
        earlier = PlaceIndex(prior.index.intrinsics)
        earlier.entries = list(entries[:k])
        assert not earlier.covers(e.T_world_cam, spacing.video_spacing_m, spacing.video_spacing_rad)


def test_merged_grids_and_objects_land_where_the_transform_puts_them() -> None:
    cfg = GridConfig(size_m=10.0)
    src = OccupancyGrids(cfg, (0.0, 0.0))
    dst = OccupancyGrids(cfg, (0.0, 0.0))
    r, c = src.to_cell(1.0, 0.0)
    src.obstacle_hits[r, c] = 5
    src.explored[src.to_cell(0.5, 0.5)] = True
    T = planar_transform(2.0, 1.0, math.pi / 2)  # src (1, 0) -> dst (2, 2)
    absorb_grids(dst, src, T)
    ((row, col),) = np.argwhere(dst.prior_hits == 5)
    assert np.allclose(dst.to_world(row, col), (2.0, 2.0), atol=0.051)
    assert dst.obstacle[row, col] and not dst.obstacle_hits.any()
    # the robot sees the floor there itself (the chair was moved): no longer an obstacle,
    # unless its own points hit it
    dst.known_free[row - 2 : row + 3, col - 2 : col + 3] = True
    dst.version += 1
    assert not dst.obstacle[row, col]
    dst.obstacle_hits[row, col] = dst.config.min_hits
    dst.version += 1
    assert dst.obstacle[row, col]
    ((row, col),) = np.argwhere(dst.prior_seen)
    assert np.allclose(dst.to_world(row, col), (1.5, 1.5), atol=0.051) and dst.has_prior
    assert not dst.explored.any()  # the robot's own explored map stays its own
    assert src.obstacle_hits.sum() == 5 and not src.prior_seen.any()
    # a wall the video's floor scan mapped (no depth on it) is an obstacle in the merged map
    wall = src.to_cell(0.0, -1.0)
    src.floor_hits[wall] = src.config.floor_min_hits
    src.version += 1
    absorb_grids(dst, src, T)
    ((row, col),) = np.argwhere(dst.prior_hits == src.config.min_hits)
    assert np.allclose(dst.to_world(row, col), (3.0, 1.0), atol=0.051) and dst.obstacle[row, col]

    feature = np.eye(4, dtype=np.float32)[0]
    chair = MappedObject(
        0, np.array([[1.0, 0.0, 0.4], [1.1, 0.0, 0.5]]), feature, 0.9, Counter(chair=3), 3, 2, 1
    )
    live = ObjectMap()
    ids = live.absorb([chair], T, step=7)
    o = live.get(ids[0])
    assert o is not None and o.unverified and o.n_in_view == 0 and o.n_detections == 3
    assert np.allclose(o.points[0, :2], (2.0, 2.0), atol=0.06)
    assert chair.points[0, 0] == 1.0 and chair.n_in_view == 2  # the source is unchanged
    live.absorb([chair], T, step=8)  # the same object again fuses, it is not duplicated
    assert len(live) == 1 and live.get(ids[0]).n_detections == 6  # type: ignore[union-attr]


def _box_points(x_m: float, y_m: float) -> np.ndarray:
    """A 0.4 m cube of points (5 cm apart) centred at (x_m, y_m, 0.4)."""
    g = np.arange(-0.2, 0.2001, 0.05)
    xx, yy, zz = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([xx.ravel() + x_m, yy.ravel() + y_m, zz.ravel() + 0.4], axis=1)


def test_the_robots_sighting_places_a_videos_object() -> None:
    """Regression: a video's object fused with the robot's own detection of it kept the
    video's points, shifted by the attach error; the goal region took in both, and the
    robot (privileged geometry) stopped short of the real bed."""
    from ranger.mapping.object_map import ObjectObservation

    feature = np.eye(4, dtype=np.float32)[1]
    shifted = MappedObject(0, _box_points(2.3, 0.0), feature, 0.8, Counter(bed=4), 4)
    live = ObjectMap()
    (oid,) = live.absorb([shifted], np.eye(4), step=3)
    seen = _box_points(2.0, 0.0)
    assert live.update([ObjectObservation("bed", 0.7, seen, feature)], step=9) == [oid]
    o = live.get(oid)
    assert o is not None and not o.unverified and o.n_detections == 5
    assert o.points[:, 0].max() < 2.25  # none of the video's points (out to 2.5 m) are left
    # and a second video of the bed, attached 0.3 m off, adds its counts, not its points
    live.absorb([shifted], np.eye(4), step=12)
    o = live.get(oid)
    assert o is not None and len(live) == 1 and o.n_detections == 9
    assert o.points[:, 0].max() < 2.25


def test_a_videos_copy_keeps_the_robots_ground_contact_stand_in() -> None:
    """Regression: the robot saw a plant before the video attached, placed by a ground-
    contact stand-in (no depth yet) where it stood; the video's copy of it, 0.6 m off (the
    tour's drift), fused and its depth points replaced the stand-in, which put the plant
    on the robot's side of a wall, and the robot stopped there. The robot's own sighting
    keeps its points; the copy adds its feature and counts."""
    from ranger.mapping.object_map import ObjectObservation

    feature = np.eye(4, dtype=np.float32)[2]
    live = ObjectMap()
    seen = ObjectObservation("plant", 0.6, _box_points(2.0, 0.0), feature, contact_range_m=3.0)
    (oid,) = live.update([seen], step=4)
    copy = MappedObject(0, _box_points(2.3, 0.0), feature, 0.9, Counter(plant=5), 5)
    assert live.absorb([copy], np.eye(4), step=12) == [oid]
    o = live.get(oid)
    assert o is not None and not o.unverified and o.n_detections == 6
    assert o.contact_range_m == 3.0 and o.points[:, 0].max() < 2.25
    # the robot's depth, when it comes, still replaces its stand-in
    assert live.update([ObjectObservation("plant", 0.7, _box_points(2.1, 0.0), feature)], 20) == [
        oid
    ]
    o = live.get(oid)
    assert o is not None and o.contact_range_m is None and o.points[:, 0].min() > 1.85


def test_placements_on_one_keyframe_do_not_attach_alone() -> None:
    """Regression: two of a video's keyframes placed on the robot's first (and only)
    keyframe agreed with each other and attached the video 0.75 m off, with perfect
    geometry; they shared that keyframe's features, and with them one wrong match. Two
    placements must come from different live views (two live frames are two views even
    when both match one keyframe of the video), and the transform is the inlier-weighted
    mean of those that agree, not the last one."""
    from ranger.context.attach import Candidate, agreed

    rad = math.radians(10.0)
    wrong = Candidate(planar_transform(0.34, 0.67, 0.01), ("live keyframe", 0), 25)
    also = Candidate(planar_transform(0.20, 0.50, 0.0), ("live keyframe", 0), 29)
    assert agreed([wrong], also, 0.5, rad) is None
    right = Candidate(planar_transform(0.02, -0.04, 0.012), ("frame", 3), 60)
    assert agreed([wrong, also], right, 0.5, rad) is None  # 0.5 m+ from both
    again = Candidate(planar_transform(-0.02, 0.04, -0.012), ("frame", 4), 60)
    T = agreed([wrong, also, right], again, 0.5, rad)
    assert T is not None
    x, y, yaw = planar_of(T)
    assert abs(x) < 1e-9 and abs(y) < 1e-9 and abs(yaw) < 1e-9
    # a second live keyframe is another view
    other = Candidate(planar_transform(0.25, 0.55, 0.0), ("live keyframe", 1), 25)
    assert agreed([wrong, also], other, 0.5, rad) is not None


def test_absorbed_grids_keep_the_video_maps_floor_veto() -> None:
    """Regression: stray depth points that the video's own floor scans outvoted came back
    as prior obstacles in the robot's map."""
    src = OccupancyGrids(GridConfig(size_m=10.0, floor_veto=0.5), (0.0, 0.0))
    stray, table = src.to_cell(1.0, 0.0), src.to_cell(-1.0, 0.0)
    src.obstacle_hits[stray], src.floor_passes[stray] = 3, 10  # open floor seen ten times
    src.obstacle_hits[table], src.floor_passes[table] = 12, 10
    src.explored[:] = True
    src.version += 1
    assert not src.obstacle[stray] and src.obstacle[table]
    dst = OccupancyGrids(GridConfig(size_m=10.0), (0.0, 0.0))
    absorb_grids(dst, src, np.eye(4))
    assert dst.prior_hits[table] == 12 and dst.obstacle[table]
    assert dst.prior_hits[stray] == 0 and not dst.obstacle[stray]
    assert src.obstacle_hits[stray] == 3  # the source is unchanged


# -- attaching and using the prior -----------------------------------------------------------
def test_a_video_with_the_target_gives_a_direct_path(
    world: SimWorld,
    text: MiniLMTextEncoder,
    tour: tuple[Path, list],
    prior: PriorMap,  # type: ignore[type-arg]
) -> None:
    _, poses = tour
    assert prior.frames_used < prior.frames_read and len(prior.keyframes) >= 10
    labels = prior.objects_per_label()
    target = next(
        c for c in ("bed", "toilet", "sofa", "tv monitor", "chair", "plant") if c in labels
    )
    start = _near_end(world, poses[-1])
    plain = _navigator(world, text, start).find(target, 300)
    nav = _navigator(world, text, start)
    nav.look()
    rep = nav.add_prior(prior)
    res = nav.find(target, 300)
    att = nav.attachments[0]
    assert att.attached and att.step is not None and att.step <= 30, att
    assert math.hypot(att.transform[0], att.transform[1]) < 0.2  # type: ignore[index]
    assert res.found and res.reason == StopReason.REACHED
    assert res.steps < plain.steps or res.steps <= 40, (res.steps, plain.steps, att)
    assert rep.source == prior.source
    # the object it stopped at was verified by the robot's own camera
    assert res.object is not None and not any(
        o.unverified for o in nav.objects if o.id == res.object.id
    )


def test_a_prior_that_leaves_nothing_reachable_is_dropped_not_obeyed(
    world: SimWorld, text: MiniLMTextEncoder, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Regression: a video attached a little off put its walls across the robot's way where
    the robot could not see the floor to clear them, and find() gave up (not_found at step
    79 of a contextual episode whose plain run found the toilet). When nothing is reachable
    any more, the prior's obstacles are dropped before giving up, and the robot's own map
    decides; what the video saw stays."""
    rows, cols = np.nonzero(world.navgrid.navigable)
    x, y = world.navgrid.to_world(rows[len(rows) // 2], cols[len(cols) // 2])
    nav = _navigator(world, text, AgentState(float(x), float(y), 0.3))
    nav.look()
    g = nav.grids
    assert g is not None
    here = nav.trajectory[-1]
    r0, c0 = g.to_cell(here.x_m, here.y_m)
    g.prior_hits[r0 + 10 : r0 + 14, c0 - 20 : c0 + 20] = 10
    g.prior_seen[r0 - 30 : r0 + 30, c0 - 30 : c0 + 30] = True
    g.has_prior = True
    g.version += 1
    seen = g.prior_seen.copy()
    dropped_at: list[int] = []
    select = nav.planner.select

    def nothing_left(ctx):  # type: ignore[no-untyped-def]
        # the planner's answer once every way is closed (what the walls in the video did)
        if not g.prior_hits.any() and not dropped_at:
            dropped_at.append(nav.steps)
        return None if g.prior_hits.any() or nav.steps < 5 else select(ctx)

    monkeypatch.setattr(nav.planner, "select", nothing_left)
    res = nav.find("bed", 30)
    assert not g.prior_hits.any() and (g.prior_seen == seen).all()
    # dropped only after the look round that comes before giving up, and then it went on
    assert dropped_at and dropped_at[0] >= 5
    assert res.reason != StopReason.NOT_FOUND or res.steps > dropped_at[0]


def test_a_video_of_another_place_does_not_attach_or_change_the_map(
    text: MiniLMTextEncoder, prior: PriorMap
) -> None:
    other = SimWorld(
        generate_scene(SceneConfig(seed=7, num_rooms=4)), SimConfig(camera=CameraConfig(320, 240))
    )
    rows, cols = np.nonzero(other.navgrid.navigable)
    x, y = other.navgrid.to_world(rows[len(rows) // 2], cols[len(cols) // 2])
    start = AgentState(float(x), float(y), 0.3)
    nav = _navigator(other, text, start)
    nav.look()
    rep = nav.add_prior(prior)
    res = nav.find("bed", 40)
    assert not rep.attached and not nav.attachments[0].attached
    assert nav.attachments[0].tries >= 30
    assert nav.grids is not None and not nav.grids.has_prior
    assert not any(o.unverified for o in nav.objects)
    baseline = _navigator(other, text, start)
    base_res = baseline.find("bed", 40)
    assert res.steps == base_res.steps and len(nav.memory) == len(baseline.memory)


def test_two_videos_of_one_place_accumulate(
    world: SimWorld,
    text: MiniLMTextEncoder,
    tour: tuple[Path, list],
    prior: PriorMap,
    tmp_path: Path,  # type: ignore[type-arg]
) -> None:
    _, poses = tour
    second = plan_tour(world, replace(TOUR, seed=5))
    path = tmp_path / "second.mp4"
    write_tour_video(world, second, path, TOUR.fps)
    nav = _navigator(world, text, _near_end(world, poses[-1]))
    nav.look()
    nav.find("bed", 20)  # attaches the first video as it looks around
    nav.add_prior(prior)
    for _ in range(12):
        if nav.attachments[0].attached:
            break
        nav.find("tv monitor", 1)
    assert nav.attachments[0].attached
    kfs = len(nav.memory)
    rep = nav.add_prior(_prior(world, text, path, nav))
    # the second video attaches through the first one's keyframes, without moving
    assert rep.attached and len(nav.memory) > kfs


def test_session_preview_errors_leave_memory_unchanged(
    world: SimWorld,
    text: MiniLMTextEncoder,
    tour: tuple[Path, list],
    tmp_path: Path,  # type: ignore[type-arg]
) -> None:
    path, poses = tour
    nav = _navigator(world, text, _near_end(world, poses[-1]))
    folder = path.parent
    session = RobotSession(
        nav,
        videos=VideoAccess((folder,)),
        video_adapter=SimVideoAdapter(get_preset("privileged"), world, text),
    )
    nav.look()
    before = (len(nav.memory), len(nav.objects), nav.steps)
    cut = folder / "cut.mp4"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    for bad, msg in (
        (str(tmp_path / "elsewhere.mp4"), "outside the folders"),
        ("missing.mp4", "no such file"),
        ("cut.mp4", "truncated|cannot be opened|poses"),
    ):
        with pytest.raises(SessionError, match=msg):
            session.preview_video(bad)
        assert (len(nav.memory), len(nav.objects), nav.steps) == before
        assert not nav.attachments
    rep = session.preview_video(path.name)
    assert rep.keyframes >= 10 and rep.map_png.startswith(b"\x89PNG")
    assert rep.frames_read == len(poses) and rep.objects
    assert rep.attached or "not attached yet" in rep.warnings[0]
    session.find("bed", 20)
    assert nav.attachments[0].attached


# -- RGB-only geometry without actions -------------------------------------------------------
def test_rgb_slam_tracks_a_video_without_actions(world: SimWorld, tour: tuple[Path, list]) -> None:  # type: ignore[type-arg]
    """The tour's first part: a look-around and a walk, tracked at constant velocity with
    no command; the yaw after a full turn and the path match the truth."""
    path, poses = tour
    slam = MonocularSlam(world.renderer.intrinsics, world.config.agent.camera_height_m)
    est, ref = [], []
    for f in open_video(path):
        if f.index > 140:
            break
        g = slam.track(f, None)
        est.append(g.T_world_cam)
        ref.append(poses[f.index].T_world_cam())
    T = frame_transform(ref[0], est[0])  # align the start
    yaw_err = []
    for e, r in zip(est, ref, strict=True):
        d = np.linalg.inv(r) @ (T @ e)
        yaw_err.append(abs(math.atan2(d[0, 2], d[2, 2])))
    assert np.median(yaw_err) < math.radians(4)
    assert slam.stats.frames == len(est) and slam.stats.keyframes >= 3
    # a frame with no action right after the first is tracked (not taken as lost)
    assert slam.stats.lost_frames < 0.2 * len(est)


def test_context_eval_runs_both_ways_on_the_same_episodes(tmp_path: Path) -> None:
    """`ranger eval --context-video`'s loop on one short tour and one start. Regression: the
    oracle-frontier preset failed there (its video navigator was built without the truth)."""
    from ranger.eval.context import ContextEvalConfig, run_context_eval
    from ranger.eval.runner import EvalConfig

    cfg = ContextEvalConfig(
        EvalConfig(
            "privileged-oracle-frontier",
            scenes=1,
            episodes_per_scene=1,
            max_steps=25,
            width=160,
            height=120,
        ),
        tmp_path / "videos",
        tour=replace(TOUR, min_duration_s=8.0, max_duration_s=12.0),
    )
    without, with_video = run_context_eval(cfg)
    a, b = without["records"], with_video["records"]
    assert isinstance(a, list) and isinstance(b, list) and len(a) == len(b) == 1
    assert a[0]["episode_id"] == b[0]["episode_id"] and a[0]["geodesic_distance_m"] >= 1.0
    ctx = with_video["context"]
    assert isinstance(ctx, dict) and ctx["videos"] == 1 and ctx["frames_read"] > 50
    assert len(list((tmp_path / "videos").glob("*.mp4"))) == 1
