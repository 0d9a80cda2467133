"""RGB-only geometry: known answers on rendered and synthetic data."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np
import pytest

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.episodes import SceneRef, generate_episodes
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.video import TourConfig
from ranger.eval.trajectory import trajectory_error, umeyama
from ranger.eval.video_geometry import (
    VideoBenchConfig,
    format_video_geometry_table,
    heading_errors_rad,
    run_video_geometry_bench,
)
from ranger.geometry.rgb.depth import PlaneSweepConfig, plane_sweep
from ranger.geometry.rgb.direct import DirectYawConfig, turn_yaw
from ranger.geometry.rgb.features import (
    FeatureConfig,
    OrbExtractor,
    bit_distances,
    descriptor_bits,
    hamming_distances,
    match_guided,
)
from ranger.geometry.rgb.manhattan import ManhattanConfig, manhattan_reading
from ranger.geometry.rgb.planar import MotionModel, PlanarPose, constant_velocity, wrap
from ranger.geometry.rgb.pose import MatchSet, PoseSolverConfig, fit_planar_pose
from ranger.geometry.rgb.pose_graph import PoseGraph, PoseGraphConfig
from ranger.geometry.rgb.scale import FloorScale, FloorScaleConfig, fit_floor_height
from ranger.geometry.rgb.slam import MonocularSlam, MonocularSlamConfig, _unchanged_but_shifted
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.planning.fmm import Pose2D
from ranger.presets import Preset, build_robot_navigator, build_sim_navigator, get_preset

H = 0.88
BARE_WALL = PlanarPose(3.53, 6.18, 0.44)  # scene 2: a wall 0.4-0.7 m away, few ORB features


@pytest.fixture(scope="module")
def apartment() -> SimWorld:
    return SimWorld(generate_scene(SceneConfig(seed=2)), SimConfig(camera=CameraConfig(640, 480)))


def _starts(world: SimWorld, n: int) -> list[PlanarPose]:
    eps = generate_episodes(world, SceneRef(seed=2), n, 0)
    return [PlanarPose(e.start_x_m, e.start_y_m, e.start_yaw_rad) for e in eps]


def _gray(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    return cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA)


def test_relative_pose_from_rendered_pairs(apartment: SimWorld) -> None:
    """A forward step with drift and a turn, fitted from ORB matches with depth, against the
    rendered truth; the prior is the commanded action, off by the actuation noise. The
    prior's sigmas are wider than the tracker's (which stay near the actuation's, see
    MotionModel): this measures what the images recover, with the true depth."""
    K = apartment.renderer.intrinsics.scaled(320, 240).K
    orb = OrbExtractor(FeatureConfig())
    motion = MotionModel(sigma_forward_m=0.05, sigma_lateral_m=0.03, sigma_turn_translation_m=0.015)
    errs_t: list[float] = []
    errs_yaw: list[float] = []
    ratios: list[float] = []
    for a in _starts(apartment, 10):
        for action, b in (
            (Action.MOVE_FORWARD, a.moved(0.28, 0.02, math.radians(1.5))),
            (Action.TURN_LEFT, a.moved(0.004, 0.0, math.radians(27.0))),
        ):
            if not apartment.navgrid.is_navigable(b.x_m, b.y_m):
                continue  # the step would end inside furniture
            ra = apartment.renderer.render(a.T_world_cam(H))
            rb = apartment.renderer.render(b.T_world_cam(H))
            fa, fb = orb(_gray(ra.rgb, (320, 240))), orb(_gray(rb.rgb, (320, 240)))
            prior, sigma = motion.predict(a, action)
            # matched as the tracker does: around where the prior puts each feature
            d_all = ra.depth_m[(fa.uv[:, 1] * 2).astype(int), (fa.uv[:, 0] * 2).astype(int)]
            P = np.c_[fa.uv, np.ones(len(fa))] @ np.linalg.inv(K).T * d_all[:, None]
            T = np.linalg.solve(prior.T_world_cam(H), a.T_world_cam(H))
            Pc = P @ T[:3, :3].T + T[:3, 3]
            pred = (Pc[:, :2] / Pc[:, 2:3]) @ np.diag([K[0, 0], K[1, 1]]) + K[:2, 2]
            i, j = match_guided(fa, pred, fb, 30.0, 64)
            if len(i) < 30:
                continue  # a bare wall in view: nothing to fit (the SLAM reports a loss)
            uv = fa.uv[i].astype(np.float64)
            m = MatchSet(
                a.T_world_cam(H), uv, d_all[i].astype(np.float64), fb.uv[j].astype(np.float64), K
            )
            fit = fit_planar_pose(m, H, 0.0, prior, sigma, [prior, a], PoseSolverConfig())
            errs_t.append(math.hypot(fit.pose.x_m - b.x_m, fit.pose.y_m - b.y_m))
            errs_yaw.append(abs(math.degrees(fit.pose.yaw_rad - b.yaw_rad)))
            ratios.append(fit.inlier_count / len(i))
    assert len(errs_t) >= 6
    # the prior alone is off by 3 cm / 1.5 deg (forward) and 3 deg (turn)
    # (a view filled by a checkered bed cover is the hard case: repeated texture)
    assert np.median(errs_t) < 0.015 and np.percentile(errs_t, 80) < 0.03
    assert np.median(errs_yaw) < 0.3 and np.percentile(errs_yaw, 80) < 0.6
    assert np.median(ratios) > 0.5


@pytest.mark.parametrize("baseline_m", [0.25, 0.0])
def test_pose_jacobian_matches_finite_differences(baseline_m: float) -> None:
    """The solver's analytic Jacobian (depth, floor-hypothesis, epipolar and at-infinity
    matches, the prior rows) against central differences of its residuals."""
    from ranger.geometry.rgb.pose import _Residuals

    rng = np.random.default_rng(5)
    K = np.array([[190.0, 0, 161.0], [0, 190.0, 118.0], [0, 0, 1]])
    ref = PlanarPose(1.0, 2.0, 0.4, math.radians(-10.0))
    cur = ref.moved(baseline_m, 0.03, math.radians(4.0))
    n = 60
    ref_uv = rng.uniform([10, 10], [310, 230], (n, 2))
    depth = rng.uniform(0.8, 5.0, n)
    depth[::3] = np.nan  # no depth: epipolar (with a baseline) or at infinity
    floor = np.zeros(n, bool)
    floor[1::5] = True
    cur_uv = ref_uv + rng.normal(0, 3.0, (n, 2))
    m = MatchSet(ref.T_world_cam(H), ref_uv, depth, cur_uv, K, floor & np.isfinite(depth))
    res = _Residuals(m, H, ref.pitch_rad, cur, np.array([0.05, 0.03, 0.05]), PoseSolverConfig())
    p = np.r_[cur.vector + np.array([0.01, -0.02, 0.01]), 0.05]
    _, r0, J = res.linearized(p)

    def stacked(q: np.ndarray) -> np.ndarray:
        return np.concatenate([res.point_residuals(q).ravel(), res.prior_residuals(q)])

    assert np.allclose(r0, stacked(p))
    eps = 1e-6
    num = np.stack(
        [(stacked(p + eps * e) - stacked(p - eps * e)) / (2 * eps) for e in np.eye(4)], axis=1
    )
    # the epipolar rows are forward differences (step 1e-4) in the solver
    assert np.allclose(J, num, rtol=1e-3, atol=2e-2 if baseline_m else 1e-5)


def test_hamming_distances_count_every_differing_bit() -> None:
    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (37, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (23, 32), dtype=np.uint8)
    b[0] = ~a[0]  # all 256 bits differ: more than a byte can count
    b[1] = a[1]
    d = hamming_distances(a, b)
    ref = np.unpackbits(a[:, None, :] ^ b[None, :, :], axis=2).sum(axis=2)
    assert d.dtype == np.float32 and d.shape == (37, 23)
    np.testing.assert_array_equal(d, ref)
    assert d[0, 0] == 256 and d[1, 1] == 0
    np.testing.assert_array_equal(d, bit_distances(descriptor_bits(a), descriptor_bits(b)))
    assert hamming_distances(a[:0], b).shape == (0, 23)


def test_floor_plane_gives_the_metric_scale() -> None:
    rng = np.random.default_rng(0)
    true_s = 1.25  # the map is 1 / 1.25 of the real size
    cam_z = H / true_s
    floor = rng.normal(0.0, 0.005, 400)
    furniture = rng.uniform(0.3, 1.5, 1200) / true_s
    z = np.concatenate([floor, furniture])
    assert fit_floor_height(z, FloorScaleConfig(), rng) == pytest.approx(0.0, abs=0.01)
    scale = FloorScale(H, FloorScaleConfig())
    s = scale.observe(cam_z, z)
    assert s == pytest.approx(true_s, rel=0.02) and scale.scale == pytest.approx(true_s, rel=0.02)
    # a table top seen as the lowest surface would double the scale: taken as a wrong floor
    table = rng.normal(0.45 / true_s, 0.005, 500)
    assert scale.observe(cam_z, table) is None and scale.estimates == 1
    # too few points: no estimate
    assert scale.observe(cam_z, floor[:30]) is None


def test_a_videos_floor_may_rescale_depth_that_shrank() -> None:
    """Regression: in a tour video (no motion prior) a walk that started after a pause was
    tracked short, its sweeps' depths came out short with it, and 20 frames later they were
    0.3x the truth; the floor said so (scale 3), but a robot's window (0.65-1.55) dropped
    every estimate and the map stayed a third of its size. A video's frames may now take
    such a scale once two floor estimates in a row agree; a robot's still never do."""
    rng = np.random.default_rng(4)
    true_s = 2.8  # the depths are 1 / 2.8 of the real ones
    cam_z = H / true_s

    def cloud() -> np.ndarray:
        floor = rng.normal(0.0, 0.003, 400)
        return np.concatenate([floor, rng.uniform(0.3, 1.5, 1200) / true_s])

    robot = FloorScale(H, FloorScaleConfig())
    assert robot.observe(cam_z, cloud()) is None and robot.observe(cam_z, cloud()) is None
    video = FloorScale(H, FloorScaleConfig())
    assert video.observe(cam_z, cloud(), video=True) is None  # one frame alone is not enough
    s = video.observe(cam_z, cloud(), video=True)
    assert s == pytest.approx(true_s, rel=0.03) and video.estimates == 1
    # a bed top taken for the floor in one frame (scale 2.3), then the floor again: ignored
    bed = FloorScale(H, FloorScaleConfig())
    top = rng.normal(0.5, 0.003, 500)
    assert bed.observe(H, top, video=True) is None
    level = np.concatenate([rng.normal(0.0, 0.003, 400), rng.uniform(0.3, 1.5, 1200)])
    assert bed.observe(H, level, video=True) == pytest.approx(1.0, rel=0.02)
    assert bed.observe(H, top, video=True) is None and bed.scale == pytest.approx(1.0, rel=0.02)


def test_depth_of_a_textured_plane() -> None:
    """A fronto-parallel plane at 2.2 m seen from two cameras 0.25 m apart (exact warp)."""
    rng = np.random.default_rng(1)
    w, h = 160, 120
    intr = CameraIntrinsics.from_hfov(w, h, 79.0)
    K = intr.K
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h * 2, w * 2)).astype(np.float32), (0, 0), 2.0)
    ref = cv2.resize(tex, (w, h), interpolation=cv2.INTER_AREA)
    d = 2.2
    T = np.eye(4)
    T[0, 3] = -0.25  # the source camera sits 0.25 m to the right
    H_ref_src = K @ (T[:3, :3] + np.outer(T[:3, 3], [0, 0, 1]) / d) @ np.linalg.inv(K)
    src = cv2.warpPerspective(ref, H_ref_src, (w, h), flags=cv2.INTER_LINEAR)
    res = plane_sweep(ref, K, [(src, T)], PlaneSweepConfig())
    good = res.quality >= 0.45
    assert good.mean() > 0.4  # the part of the plane both cameras see
    assert np.median(np.abs(res.depth_m[good] - d) / d) < 0.03
    # no baseline, no depth: a pure rotation leaves every pixel untrusted
    R = np.eye(4)
    c, s = math.cos(0.2), math.sin(0.2)
    R[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    rot = plane_sweep(ref, K, [(ref, R)], PlaneSweepConfig())
    assert (rot.quality >= 0.45).mean() < 0.02


def test_pose_graph_removes_injected_drift() -> None:
    """A 4 x 4 m square walked with 3 deg of heading drift per leg; one loop edge (end seen
    from the start) pulls the end back."""
    truth = [
        PlanarPose(0, 0, 0),
        PlanarPose(4, 0, math.pi / 2),
        PlanarPose(4, 4, math.pi),
        PlanarPose(0, 4, -math.pi / 2),
        PlanarPose(0, 0.2, 0),
    ]
    est = [truth[0]]
    drift = math.radians(3.0)
    for a, b in itertools.pairwise(truth):
        f, left, dyaw = a.delta_to(b)
        est.append(est[-1].moved(f, left, dyaw + drift))
    g = PoseGraph(PoseGraphConfig())
    for k, p in enumerate(est):
        g.add_node(k, p)
        if k:
            g.add_odometry(k - 1, k, est[k - 1], p, steps=16)
    g.add_loop(0, 4, truth[0], truth[4])
    out = g.optimize()
    before = math.hypot(est[4].x_m - truth[4].x_m, est[4].y_m - truth[4].y_m)
    after = math.hypot(out[4].x_m - truth[4].x_m, out[4].y_m - truth[4].y_m)
    assert before > 0.4 and after < before / 4
    assert g.loop_count == 1


def _frame(rgb: np.ndarray, i: int) -> Frame:
    return Frame(rgb, float(i), i)


def _turned_away(
    world: SimWorld, blank_action: Action | None
) -> tuple[MonocularSlam, PlanarPose, PlanarPose, int]:
    """A step forward (it gives the keyframe's features a depth to verify against), three
    30 deg turns on the spot, then a black frame (tracking lost) after blank_action.
    Returns the SLAM, the start, the pose after the step and the next frame index."""
    start = next(p for p in _starts(world, 6) if _textured(world, p))
    slam = MonocularSlam(world.renderer.intrinsics, H)
    seq = [(None, start), (Action.MOVE_FORWARD, start.moved(0.25, 0, 0))]
    p = seq[-1][1]
    for _ in range(3):
        p = p.moved(0, 0, math.radians(30))
        seq.append((Action.TURN_LEFT, p))
    for i, (act, pose) in enumerate(seq):
        geo = slam.track(_frame(world.renderer.render(pose.T_world_cam(H)).rgb, i), act)
        assert geo.tracking_ok
    blank = np.zeros_like(world.renderer.render(start.T_world_cam(H)).rgb)
    lost = slam.track(_frame(blank, len(seq)), blank_action)
    assert not lost.tracking_ok and slam.stats.lost_frames == 1
    return slam, start, seq[1][1], len(seq) + 1


def test_relocalisation_after_a_blank_frame(apartment: SimWorld) -> None:
    """Turning on the spot, a black frame (tracking lost), then a view the active keyframe
    does not share but an older one does: found by retrieval and verified."""
    slam, start, back, i = _turned_away(apartment, None)
    # back to the view after the step (90 deg from where tracking thinks it looks)
    geo = slam.track(_frame(apartment.renderer.render(back.T_world_cam(H)).rgb, i), None)
    assert geo.tracking_ok and slam.stats.relocalisations == 1
    est = Pose2D.from_T_world_cam(geo.T_world_cam)
    # the map frame is the first frame's: compare with the truth expressed in it
    f, left, dyaw = start.delta_to(back)
    assert math.hypot(est.x_m - f, est.y_m - left) < 0.08
    assert abs(math.degrees(est.yaw_rad - dyaw)) < 2.0


def test_a_relocalisation_the_commands_cannot_explain_is_not_believed(
    apartment: SimWorld,
) -> None:
    """Regression: a relocalisation was accepted however far it was from the commanded
    motion, and a wrong one threw the heading by 18 deg after four frames lost on a turn
    (scene 0 ep 1). The sequence of the test above, but commanded: the robot was told to
    turn left twice more, and the view that verifies against an older keyframe lies 150
    deg from there. With a robot's commands that is not believed; the same view without
    a command (a video) relocalises (test above)."""
    slam, _, back, i = _turned_away(apartment, Action.TURN_LEFT)
    predicted = slam.pose
    geo = slam.track(
        _frame(apartment.renderer.render(back.T_world_cam(H)).rgb, i), Action.TURN_LEFT
    )
    assert slam.stats.relocalisations == 0 and not geo.tracking_ok
    # the pose stays the prediction (one more commanded turn), not the far-off view's
    assert abs(math.degrees(wrap(slam.pose.yaw_rad - predicted.yaw_rad)) - 30.0) < 10.0


def _textured(world: SimWorld, p: PlanarPose) -> bool:
    g = _gray(world.renderer.render(p.T_world_cam(H)).rgb, (320, 240))
    return len(OrbExtractor(FeatureConfig())(g)) > 300


def test_blocked_move_is_detected_from_the_unchanged_image(apartment: SimWorld) -> None:
    slam = MonocularSlam(apartment.renderer.intrinsics, H)
    p = _starts(apartment, 1)[0]
    rgb = apartment.renderer.render(p.T_world_cam(H)).rgb
    slam.track(_frame(rgb, 0), None)
    geo = slam.track(_frame(rgb, 1), Action.MOVE_FORWARD)
    assert not geo.moved and geo.tracking_ok
    assert np.allclose(geo.T_world_cam[:3, 3], [0, 0, H], atol=1e-6)


def test_a_blocked_move_is_detected_when_tracking_fails(apartment: SimWorld) -> None:
    """Regression: a forward move into a wall whose tracking failed walked the pose on by
    the commanded step (in scene 4 ep 0, 14 of 60 bumps), and the map's walls moved away
    from the real ones. The picture then is the last one shifted by the degree or so that a
    blocked move still turns; a real step also magnifies it. Tracking is made to fail here
    by asking for more inliers than there are features."""
    p = _starts(apartment, 1)[0]
    cfg = MonocularSlamConfig(min_inliers=10**6)

    def run(after: PlanarPose) -> tuple[bool, np.ndarray]:
        slam = MonocularSlam(apartment.renderer.intrinsics, H, cfg)
        slam.track(_frame(apartment.renderer.render(p.T_world_cam(H)).rgb, 0), None)
        rgb = apartment.renderer.render(after.T_world_cam(H)).rgb
        geo = slam.track(_frame(rgb, 1), Action.MOVE_FORWARD)
        assert not geo.tracking_ok
        return geo.moved, geo.T_world_cam[:3, 3]

    moved, xyz = run(p.moved(0.0, 0.0, math.radians(1.5)))  # bumped, turned 1.5 degrees
    assert not moved and np.allclose(xyz, [0, 0, H], atol=1e-6)
    moved, xyz = run(p.moved(0.25, 0.0, 0.0))  # a real step: the prior walks on
    assert moved and xyz[0] > 0.2


def test_a_tracked_step_that_only_shifted_the_picture_was_blocked() -> None:
    """Regression: in scene 5 ep 0 the robot's side caught a bookshelf while it headed for
    a chair 1.5 m ahead. Tracking followed the blocked moves as steps of 0.17-0.18 m (the
    features it tracked were far away, where a step barely moves them, so the motion prior
    walked the pose on); the robot believed itself at the chair and stopped 0.4 m short.
    The same commands and actuation noise, replayed: each blocked move is seen as one."""
    world = SimWorld(generate_scene(SceneConfig(seed=5)), SimConfig(camera=CameraConfig(640, 480)))
    ep = generate_episodes(world, SceneRef(seed=5), 5, 0)[0]
    env = SimEnv(world, seed=500)
    slam = MonocularSlam(env.intrinsics, env.camera_height_m)
    slam.track(env.reset(AgentState(ep.start_x_m, ep.start_y_m, ep.start_yaw_rad)), None)
    L, R, F = Action.TURN_LEFT, Action.TURN_RIGHT, Action.MOVE_FORWARD
    blocked = 0
    for a in [L] * 6 + [F, F, R, F, F, F, F]:
        s0, p0 = env.privileged.state, slam.pose
        env.act(a)
        geo = slam.track(env.observe(), a)
        s1 = env.privileged.state
        true_m = math.hypot(s1.x_m - s0.x_m, s1.y_m - s0.y_m)
        est_m = math.hypot(slam.pose.x_m - p0.x_m, slam.pose.y_m - p0.y_m)
        if a == F and true_m < 0.01:
            blocked += 1
            assert not geo.moved and est_m < 0.01, (blocked, est_m)
        elif a == F:
            assert geo.moved and abs(est_m - true_m) < 0.05
    assert blocked == 3 and slam.stats.lost_frames <= 1  # the blocked ones were tracked


def test_a_turn_shifts_the_picture_and_a_step_magnifies_it(apartment: SimWorld) -> None:
    """The blocked-move test: a sub-pixel shift (a bump's turn) is undone, a 5% zoom (a
    step towards a wall 5 m off) is not, on a view textured enough that resampling alone
    leaves a few grey levels."""
    p = next(q for q in _starts(apartment, 6) if _textured(apartment, q))
    a = _gray(apartment.renderer.render(p.T_world_cam(H)).rgb, (160, 120)).astype(np.float32)
    shift = cv2.warpAffine(a, np.float32([[1, 0, 1.6], [0, 1, 0.3]]), (160, 120))
    zoom = cv2.warpAffine(a, cv2.getRotationMatrix2D((80, 60), 0.0, 1.05), (160, 120))
    assert _unchanged_but_shifted(a, shift, 0.0, 0.4)
    assert not _unchanged_but_shifted(a, zoom, 2.0, 0.4)


def test_ate_agrees_with_evo() -> None:
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D

    rng = np.random.default_rng(3)
    n = 60
    t = np.linspace(0, 6, n)
    ref = np.c_[np.cos(t) * 2, np.sin(t) * 1.5, np.zeros(n)]
    c, s = math.cos(0.7), math.sin(0.7)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    est = 0.8 * (ref + rng.normal(0, 0.05, ref.shape) * [1, 1, 0]) @ Rz.T + [1.0, -2.0, 0.0]
    ours = trajectory_error(est[:, :2], ref[:, :2])
    quat = np.tile([1.0, 0, 0, 0], (n, 1))
    traj_ref = PoseTrajectory3D(ref, quat, t)
    traj_est = PoseTrajectory3D(est, quat, t)
    traj_est.align(traj_ref, correct_scale=True)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    assert ours.ate_rmse_m == pytest.approx(
        ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-6
    )
    assert ours.scale_error == pytest.approx(abs(1 - 1 / 0.8), rel=0.05)
    with pytest.raises(ValueError):
        umeyama(est[:1, :2], ref[:1, :2])


class _NoPrivileged(SimEnv):
    """A simulator whose ground truth must not be touched."""

    @property
    def privileged(self):  # type: ignore[no-untyped-def, override]
        raise AssertionError("the RGB-only stack touched the simulator's privileged interface")


def test_rgb_only_stack_never_touches_the_privileged_interface(
    tiny_preset: Callable[[Preset], Preset],
) -> None:
    """Geometry and model perception (tiny random models) on a simulator that raises on any
    ground-truth access; the same episode with the simulator's semantic sensor fails."""
    world = SimWorld(
        generate_scene(SceneConfig(seed=1, num_rooms=3)), SimConfig(camera=CameraConfig(320, 240))
    )
    env = _NoPrivileged(world, seed=0)
    env.reset(AgentState(*_starts_xy(world)))
    nav = build_sim_navigator(tiny_preset(get_preset("paper-rgb")), env, MiniLMTextEncoder())
    res = nav.find("bed", max_steps=16)
    assert res.steps >= 1 and nav.grids is not None
    with pytest.raises(AssertionError, match="privileged"):
        build_sim_navigator(get_preset("rgb"), env, MiniLMTextEncoder()).find("bed", max_steps=2)


def _starts_xy(world: SimWorld) -> tuple[float, float, float]:
    rows, cols = np.nonzero(world.navgrid.navigable)
    k = len(rows) // 2
    x, y = world.navgrid.to_world(rows[k], cols[k])
    return float(x), float(y), 0.3


def test_dead_reckoning_config_ignores_the_images(apartment: SimWorld) -> None:
    dr = MonocularSlam(
        apartment.renderer.intrinsics, H, MonocularSlamConfig(visual_correction=False)
    )
    p = _starts(apartment, 1)[0]
    rgb = apartment.renderer.render(p.T_world_cam(H)).rgb
    dr.track(_frame(rgb, 0), None)
    geo = dr.track(_frame(rgb, 1), Action.MOVE_FORWARD)  # the image did not change
    assert geo.moved and np.allclose(geo.T_world_cam[:3, 3], [0.25, 0, H])


class _CameraOnly:
    """A robot with a camera and wheels and nothing else (no depth, no odometry)."""

    def __init__(self, env: SimEnv) -> None:
        self._env = env

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._env.intrinsics

    @property
    def camera_height_m(self) -> float:
        return self._env.camera_height_m

    def observe(self) -> Frame:
        return self._env.observe()

    def act(self, action: Action) -> None:
        self._env.act(action)


def test_a_camera_only_robot_needs_an_rgb_preset(
    tiny_preset: Callable[[Preset], Preset],
) -> None:
    world = SimWorld(
        generate_scene(SceneConfig(seed=1, num_rooms=3)), SimConfig(camera=CameraConfig(320, 240))
    )
    sim = SimEnv(world, seed=0)
    sim.reset(AgentState(*_starts_xy(world)))
    robot = _CameraOnly(sim)
    with pytest.raises(ValueError, match="depth and odometry"):
        build_robot_navigator(tiny_preset(get_preset("paper")), robot)
    nav = build_robot_navigator(tiny_preset(get_preset("paper-rgb")), robot, step=(0.2, 20.0))
    assert isinstance(nav.geometry, MonocularSlam)
    motion = nav.geometry.config.motion
    assert motion.forward_m == 0.2 and motion.turn_rad == pytest.approx(math.radians(20.0))
    res = nav.find("bed", max_steps=3)
    assert res.steps == 3 and nav.grids is not None


def test_turning_full_circle_closes_a_loop(apartment: SimWorld) -> None:
    """After a step (depth) and twelve 30-degree turns the camera looks where it started: the
    new keyframe is matched with the first ones, a loop edge joins them and the pose graph
    brings the heading back."""
    start = next(p for p in _starts(apartment, 8) if _textured(apartment, p))
    slam = MonocularSlam(apartment.renderer.intrinsics, H)
    truth = [start, start.moved(0.25, 0, 0)]
    acts: list[Action | None] = [None, Action.MOVE_FORWARD]
    p = truth[-1]
    for _ in range(12):
        p = p.moved(0.0, 0.0, math.radians(30.5))  # the robot over-turns a little
        truth.append(p)
        acts.append(Action.TURN_LEFT)
    geo = None
    for i, (act, pose) in enumerate(zip(acts, truth, strict=True)):
        geo = slam.track(_frame(apartment.renderer.render(pose.T_world_cam(H)).rgb, i), act)
    assert geo is not None and slam.stats.loop_closures >= 1
    est = Pose2D.from_T_world_cam(geo.T_world_cam)
    true_yaw = truth[-1].yaw_rad - start.yaw_rad
    err = (est.yaw_rad - true_yaw + math.pi) % (2 * math.pi) - math.pi
    assert abs(math.degrees(err)) < 1.5


def test_an_off_centre_principal_point(apartment: SimWorld) -> None:
    """Regression: the keyframes' depth maps took their size from the principal point
    (2 cx x 2 cy), which for a real camera's calibration is not the image size."""
    intr = apartment.renderer.intrinsics
    calibrated = CameraIntrinsics(intr.width, intr.height, intr.fx, intr.fy, 300.0, 252.0)
    slam = MonocularSlam(calibrated, H)
    start = next(p for p in _starts(apartment, 6) if _textured(apartment, p))
    seq = [(None, start), (Action.MOVE_FORWARD, start.moved(0.25, 0, 0))]
    seq.append((Action.MOVE_FORWARD, seq[-1][1].moved(0.25, 0, 0)))
    geo = None
    for i, (act, pose) in enumerate(seq):
        geo = slam.track(_frame(apartment.renderer.render(pose.T_world_cam(H)).rgb, i), act)
    assert geo is not None and geo.point_map is not None
    assert geo.point_map.confidence.shape == (120, 160)


def test_a_fit_far_from_the_commanded_motion_is_not_believed() -> None:
    # actuation spreads ~1 degree and a few cm per step; a fit on mis-depthed features that
    # jumps 8 degrees and 0.35 m sideways is a bad fit, a blocked move is not
    m = MotionModel()
    start = PlanarPose(1.0, 2.0, 0.3)
    pred, sigma = m.predict(start, Action.MOVE_FORWARD)
    assert m.plausible(
        pred, pred.moved(0.03, -0.02, math.radians(2.0)), sigma, Action.MOVE_FORWARD, 3.0
    )
    assert m.plausible(pred, start, sigma, Action.MOVE_FORWARD, 3.0)  # blocked
    bad = [
        pred.moved(0.0, 0.35, 0.0),  # sideways
        pred.moved(0.3, 0.0, 0.0),  # ran on
        pred.moved(0.0, 0.0, math.radians(12.0)),  # heading swung
        start.moved(-0.3, 0.0, 0.0),  # backwards
    ]
    assert not any(m.plausible(pred, p, sigma, Action.MOVE_FORWARD, 3.0) for p in bad)
    # a turn may not translate, and its angle spreads by the turn sigma
    tpred, tsig = m.predict(start, Action.TURN_LEFT)
    assert m.plausible(
        tpred, tpred.moved(0.01, 0.0, math.radians(6.0)), tsig, Action.TURN_LEFT, 3.0
    )
    assert not m.plausible(tpred, tpred.moved(0.2, 0.0, 0.0), tsig, Action.TURN_LEFT, 3.0)


def _turn_at_bare_wall(
    world: SimWorld, turns: list[float], action: Action | None, cfg: MonocularSlamConfig
) -> tuple[MonocularSlam, Pose2D]:
    """A SLAM that saw the view from BARE_WALL turn in place by turns (radians), each frame
    given action; the last pose it estimated."""
    slam = MonocularSlam(world.renderer.intrinsics, H, cfg)
    p = BARE_WALL
    geo = slam.track(_frame(world.renderer.render(p.T_world_cam(H)).rgb, 0), None)
    for i, t in enumerate(turns):
        p = p.moved(0.0, 0.0, t)
        geo = slam.track(_frame(world.renderer.render(p.T_world_cam(H)).rgb, i + 1), action)
    return slam, Pose2D.from_T_world_cam(geo.T_world_cam)


def test_a_turn_facing_a_bare_wall_is_measured_from_the_pictures(apartment: SimWorld) -> None:
    """Regression: facing a bare wall ORB finds almost no features, every turn was lost and
    took the commanded 30 degrees, and in scene 0 ep 2 the heading was 7 degrees off after
    the initial scan. A lost turn's yaw now comes from aligning the pictures (direct.py)."""
    turns = [math.radians(d) for d in (34.0, 27.5, 34.0)]  # the commanded turn is 30
    slam, est = _turn_at_bare_wall(apartment, turns, Action.TURN_LEFT, MonocularSlamConfig())
    assert slam.stats.lost_frames == 3  # the premise: too few features to track
    assert slam.stats.direct_turns == 3
    assert math.degrees(abs(wrap(est.yaw_rad - sum(turns)))) < 1.0
    no_direct = MonocularSlamConfig(direct=DirectYawConfig(enabled=False))
    prior_only, est = _turn_at_bare_wall(apartment, turns, Action.TURN_LEFT, no_direct)
    assert prior_only.stats.direct_turns == 0
    assert math.degrees(abs(wrap(est.yaw_rad - sum(turns)))) > 5.0

    # where features track, the measured turn is the prior they refine
    textured = next(p for p in _starts(apartment, 6) if _textured(apartment, p))
    slam = MonocularSlam(apartment.renderer.intrinsics, H)
    p = textured
    slam.track(_frame(apartment.renderer.render(p.T_world_cam(H)).rgb, 0), None)
    for i, t in enumerate(turns[:2]):
        p = p.moved(0.0, 0.0, t)
        geo = slam.track(
            _frame(apartment.renderer.render(p.T_world_cam(H)).rgb, i + 1), Action.TURN_LEFT
        )
        assert geo.tracking_ok
    yaw = Pose2D.from_T_world_cam(geo.T_world_cam).yaw_rad
    assert slam.stats.direct_turns == 2 and math.degrees(abs(wrap(yaw - sum(turns[:2])))) < 0.5

    # pictures that cannot tell give no turn: blank, or of two different places
    K = apartment.renderer.intrinsics.scaled(160, 120).K
    blank = np.full((120, 160), 90.0, np.float32)
    here = _gray(apartment.renderer.render(BARE_WALL.T_world_cam(H)).rgb, (160, 120))
    elsewhere = _gray(
        apartment.renderer.render(_starts(apartment, 1)[0].T_world_cam(H)).rgb, (160, 120)
    )
    cfg = DirectYawConfig()
    sigma = math.radians(5.0)
    assert turn_yaw(blank, blank, K, BARE_WALL.pitch_rad, turns[0], sigma, cfg) is None
    assert turn_yaw(here, elsewhere, K, BARE_WALL.pitch_rad, turns[0], sigma, cfg) is None


def test_a_lost_video_frame_takes_its_turn_from_the_pictures(apartment: SimWorld) -> None:
    """Regression: a video frame that could not be tracked coasted on the last velocity, and
    in a look-around facing a bare wall a spin carried on after it had turned back (one
    tour: 57 degrees of heading and 1.5 m of walk in ten lost frames). Every video frame's
    turn in place is now measured by aligning the pictures: the features' prior, and the
    pose when they fail."""
    turns = [math.radians(d) for d in (6.0, 6.0, 6.0, -6.0, -6.0)]

    def run(cfg: MonocularSlamConfig) -> tuple[MonocularSlam, float]:
        slam, est = _turn_at_bare_wall(apartment, turns, None, cfg)
        assert math.hypot(est.x_m, est.y_m) < 0.05  # turned in place
        return slam, math.degrees(abs(wrap(est.yaw_rad - sum(turns))))

    slam, err = run(MonocularSlamConfig())
    assert slam.stats.lost_frames == len(turns)  # the premise: too few features to track
    assert slam.stats.direct_turns == len(turns) and err < 1.0
    coasting, err_coast = run(MonocularSlamConfig(direct=DirectYawConfig(enabled=False)))
    assert coasting.stats.direct_turns == 0 and err_coast > 5.0


def test_a_video_frame_is_predicted_along_its_heading() -> None:
    """Regression: a video frame (no command) was predicted at the last frame's full
    velocity, sideways part included. On the tours' straight walks the fits showed 3-4 cm
    of sideways motion per 18 cm frame where the camera moved straight ahead (its heading
    error, traded for an offset), and carried on it bent the next prediction the same way:
    about 1 degree of heading a frame. The prediction keeps the forward motion and the turn
    rate, not the sideways motion."""
    prev = PlanarPose(1.0, 2.0, 0.5, -0.1)
    velocity = (0.18, 0.04, math.radians(3.0))
    pred = constant_velocity(prev, velocity, MonocularSlamConfig().video_sideways_carry)
    forward, left, dyaw = prev.delta_to(pred)
    assert forward == pytest.approx(0.18) and dyaw == pytest.approx(math.radians(3.0))
    assert left == pytest.approx(0.0, abs=1e-12) and pred.pitch_rad == prev.pitch_rad
    assert prev.delta_to(constant_velocity(prev, velocity, 1.0))[1] == pytest.approx(0.04)


def test_heading_errors_are_taken_about_the_mean_offset() -> None:
    rng = np.random.default_rng(3)
    ref_yaw = rng.uniform(-math.pi, math.pi, 40)
    est_yaw = np.array([wrap(y + math.radians(170.0)) for y in ref_yaw])  # another frame
    assert np.abs(heading_errors_rad(est_yaw, ref_yaw)).max() < 1e-9
    est_yaw[7] = wrap(est_yaw[7] + math.radians(20.0))
    err = np.degrees(heading_errors_rad(est_yaw, ref_yaw))
    rest = np.delete(err, 7)
    assert abs(err[7] - rest[0] - 20.0) < 1e-6 and np.allclose(rest, rest[0])
    assert abs(rest[0]) < 1.0


def test_the_tour_video_bench_scores_the_slam_against_the_recorded_poses(tmp_path) -> None:  # type: ignore[no-untyped-def]
    tour = TourConfig(
        pitch_deg=0.0, pitch_bob_deg=0.5, look_around=False, min_duration_s=6.0, max_duration_s=8.0
    )
    cfg = VideoBenchConfig(tmp_path, scenes=1, seed=2, width=320, height=240, tour=tour)
    report = run_video_geometry_bench(cfg)
    (r,) = report["records"]  # type: ignore[misc]
    assert (tmp_path / r["video"]).is_file()  # rendered into the folder, for the next run
    assert 20 <= r["frames_used"] <= r["frames_read"] <= 81
    assert r["path_length_m"] > 1.0
    # the poses compared are the frames' own: tracking this short tour is close
    assert r["ate_rigid_rmse_m"] < 0.5 and r["heading_rmse_deg"] < 5.0
    # configured as a preview's SLAM (video_config): the video's frames take their heading
    # from the lines too, most of them
    assert r["manhattan_frames"] >= r["frames_used"] // 2
    assert "mean" in format_video_geometry_table(report)


def test_a_lost_turn_takes_its_heading_from_the_buildings_lines(apartment: SimWorld) -> None:
    """The heading drifted by what each lost or badly tracked frame added (one robot run
    19 degrees off by step 300; the tours 5-11 degrees rms). The building's square lines
    (rgb.manhattan) give the heading outright: with tracking refused on every frame and no
    turns measured from the pictures, three turns of 36 degrees commanded as 30 come out
    right with them, and 18 degrees off without."""
    start = next(
        p
        for p in _starts(apartment, 8)
        if manhattan_reading(
            _gray(apartment.renderer.render(p.T_world_cam(H)).rgb, (320, 240)),
            apartment.renderer.intrinsics.scaled(320, 240).K,
            0.0,
            ManhattanConfig(),
        )
        is not None
    )
    never_tracked = replace(
        MonocularSlamConfig(), min_inliers=100_000, direct=DirectYawConfig(enabled=False)
    )

    def run(cfg: MonocularSlamConfig) -> tuple[MonocularSlam, float]:
        slam = MonocularSlam(apartment.renderer.intrinsics, H, cfg)
        p = start
        geo = slam.track(_frame(apartment.renderer.render(p.T_world_cam(H)).rgb, 0), None)
        for i in range(3):
            p = p.moved(0.0, 0.0, math.radians(36.0))
            geo = slam.track(
                _frame(apartment.renderer.render(p.T_world_cam(H)).rgb, i + 1), Action.TURN_LEFT
            )
        yaw = Pose2D.from_T_world_cam(geo.T_world_cam).yaw_rad
        return slam, math.degrees(abs(wrap(yaw - (p.yaw_rad - start.yaw_rad))))

    slam, err = run(never_tracked)
    assert slam.stats.lost_frames == 3 and slam.stats.manhattan_frames >= 2 and err < 1.0
    slam, err = run(replace(never_tracked, manhattan=None))
    assert slam.stats.manhattan_frames == 0 and err > 15.0


def test_a_videos_slam_takes_the_video_manhattan_setting(apartment: SimWorld) -> None:
    """A video's SLAM (for_video, and the tour bench) takes video_manhattan for manhattan:
    on by default since the loose forward prior came with it (session 35; on its own, with
    the 0.12 m prior, the 30 contextual episodes did worse: SR 0.567, SPL 0.279 against
    0.700 / 0.381 without it), and None turns it off for a video alone."""
    intr = apartment.renderer.intrinsics
    robot = MonocularSlam(intr, H)
    assert robot.config.manhattan is not None
    video = robot.for_video(intr, H, 0.0).config
    assert video.manhattan == robot.config.video_manhattan == ManhattanConfig()
    assert video.video_sigma[0] >= 0.3  # a kept frame of a walk moves 0.2-0.3 m
    off = replace(MonocularSlamConfig(), video_manhattan=None)
    assert MonocularSlam(intr, H, off).for_video(intr, H, 0.0).config.manhattan is None
    assert MonocularSlam(intr, H, off).config.manhattan is not None
