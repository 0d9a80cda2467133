"""RGB-only geometry backend: planar keyframe SLAM from a monocular camera.

Per frame: ORB features at a reduced resolution are matched against the active keyframe
(guided by where the commanded motion predicts them), a robust 3-DOF pose is fitted with the
motion as a prior (pose.py), dense depth comes from a plane sweep against earlier views with
a baseline (depth.py), and is scaled to meters by the floor seen at the known camera height
(scale.py). Keyframes are added when fewer than kf_match_frac of the keyframe's features are
still matched; each keyframe fuses the depth of the frames tracked against it (running
weighted average), which gives its features the depth that tracking uses. New keyframes are
checked against older ones found by image retrieval; a verified match adds a loop edge to
the pose graph (pose_graph.py, GTSAM). A frame that cannot be tracked (blank, blurred, dark)
keeps the predicted pose and is relocalised against the keyframes by retrieval plus
geometric verification.

Reads only: RGB frames, the commanded action, intrinsics and the camera height.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.geometry.base import CONFIDENCE_THRESHOLD, GeometryEstimate, PointMap
from ranger.geometry.rgb.config import (
    MIN_QUALITY,
    MonocularSlamConfig,
    confidence,
    video_config,
)
from ranger.geometry.rgb.dense import DenseDepth
from ranger.geometry.rgb.direct import turn_yaw
from ranger.geometry.rgb.features import Features, OrbExtractor, match_global, match_guided
from ranger.geometry.rgb.keyframes import Keyframe, KeyframeDepth, View, global_descriptor
from ranger.geometry.rgb.manhattan import (
    ManhattanConfig,
    building_orientation,
    gated_yaw,
    manhattan_reading,
)
from ranger.geometry.rgb.planar import PlanarPose, constant_velocity, wrap
from ranger.geometry.rgb.pose import MatchSet, PoseFit, fit_planar_pose
from ranger.geometry.rgb.pose_graph import PoseGraph
from ranger.geometry.rgb.scale import FloorScale

__all__ = ["MonocularSlam", "MonocularSlamConfig", "SlamStats"]


@dataclass(frozen=True)
class SlamStats:
    """Counters since reset: frames, keyframes made, frames with tracking lost,
    relocalisations, loop closures, frames with depth, current metric scale factor, the
    turns measured by aligning the pictures (direct.py), and the frames whose heading the
    building's square lines gave (manhattan.py)."""

    frames: int
    keyframes: int
    lost_frames: int
    relocalisations: int
    loop_closures: int
    depth_frames: int
    scale: float
    direct_turns: int = 0
    manhattan_frames: int = 0


def _unchanged(a: np.ndarray, b: np.ndarray, tolerance: float) -> bool:
    """Whether two grey images (0-255) show the same picture: mean absolute difference
    below tolerance grey levels."""
    return float(np.abs(a - b).mean()) < tolerance


def _unchanged_but_shifted(
    a: np.ndarray, b: np.ndarray, tolerance: float, ratio: float = 0.0
) -> bool:
    """Whether grey image b (float32, 0-255) is image a shifted by a few pixels: the mean
    absolute difference after undoing the shift that phase correlation finds (border
    cropped) is below tolerance grey levels, or below ratio times the difference before.
    A small turn shifts the picture; a step forward also magnifies it, which no shift
    undoes. (The ratio keeps a strongly textured view, whose resampling alone leaves a few
    grey levels, from passing for a step.)"""
    (dx, dy), _ = cv2.phaseCorrelate(a, b)
    h, w = a.shape
    mx, my = int(abs(dx)) + 2, int(abs(dy)) + 2
    if 2 * mx >= w or 2 * my >= h:
        return False
    shift = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]], dtype=np.float32)
    shifted = cv2.warpAffine(a, shift, (w, h))
    after = float(np.abs(shifted - b)[my:-my, mx:-mx].mean())
    return after < tolerance or after < ratio * float(np.abs(a - b)[my:-my, mx:-mx].mean())


class MonocularSlam:
    """GeometryBackend from RGB alone (see the module docstring)."""

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        camera_height_m: float,
        config: MonocularSlamConfig | None = None,
        initial_pitch_rad: float = 0.0,
    ) -> None:
        cfg = config or MonocularSlamConfig()
        self.config = cfg
        self._initial_pitch = initial_pitch_rad
        self._intr = intrinsics
        self._h = camera_height_m
        tw = min(cfg.tracking_width_px, intrinsics.width)
        self._track_size = (tw, round(intrinsics.height * tw / intrinsics.width))
        s = max(1, intrinsics.width // cfg.depth_width_px)
        self._stride = s
        self._depth_size = (intrinsics.width // s, intrinsics.height // s)
        self._K_track = intrinsics.scaled(*self._track_size).K
        K_depth = intrinsics.scaled(*self._depth_size).K
        rays = intrinsics.scaled(*self._depth_size).pixel_rays()
        w, h = self._depth_size
        self._rays_z1 = (rays / rays[:, 2:3]).reshape(h, w, 3)
        self._kf_depth = KeyframeDepth(
            K_depth, self._rays_z1, self._track_size[0], camera_height_m, MIN_QUALITY
        )
        self._K_depth = K_depth
        self._orb = OrbExtractor(cfg.features)
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def for_video(
        self, intrinsics: CameraIntrinsics, camera_height_m: float, pitch_rad: float
    ) -> MonocularSlam:
        """A fresh SLAM of the same configuration for another camera (a video's), level at
        pitch_rad and moving on the floor at camera_height_m."""
        return MonocularSlam(intrinsics, camera_height_m, video_config(self.config), pitch_rad)

    def reset(self) -> None:
        self._pose = PlanarPose(pitch_rad=self._initial_pitch)
        self._velocity = (0.0, 0.0, 0.0)
        self._frames = 0
        self._keyframes: dict[int, Keyframe] = {}
        self._active: Keyframe | None = None
        self._recent: deque[View] = deque(maxlen=self.config.recent_views)
        self._graph = PoseGraph(self.config.graph)
        self._scale = FloorScale(self._h, self.config.floor)
        self._dense = DenseDepth(
            self.config, self._K_track, self._K_depth, self._rays_z1, self._h, self._scale
        )
        self._lost_run = 0
        self._lost_var = np.zeros(3)  # prior variance accumulated over the lost frames
        self._lost = 0
        self._relocs = 0
        self._direct_turns = 0
        self._depth_frames = 0
        self._kf_made = 0
        self._steps_since_kf = 0
        self._last_match_frac = 1.0
        self._last_gray: np.ndarray | None = None
        self._alpha: float | None = None  # the building's orientation (map frame, mod 90 deg)
        self._manhattan_frames = 0

    @property
    def pose(self) -> PlanarPose:
        return self._pose

    @property
    def stats(self) -> SlamStats:
        return SlamStats(
            self._frames,
            self._kf_made,
            self._lost,
            self._relocs,
            self._graph.loop_count,
            self._depth_frames,
            self._scale.scale,
            self._direct_turns,
            self._manhattan_frames,
        )

    # -- per frame ------------------------------------------------------------------------
    def track(self, frame: Frame, action: Action | None) -> GeometryEstimate:
        if frame.rgb.shape[:2] != (self._intr.height, self._intr.width):
            raise ValueError(
                f"frame is {frame.width}x{frame.height}, the camera is {self._intr.width}x{self._intr.height}"
            )
        cfg = self.config
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        g_track = cv2.resize(gray, self._track_size, interpolation=cv2.INTER_AREA)
        g_depth = cv2.resize(gray, self._depth_size, interpolation=cv2.INTER_AREA).astype(
            np.float32
        )
        feats = self._orb(g_track)
        first = self._frames == 0
        self._frames += 1
        self._steps_since_kf += 1
        prev = self._pose
        video = action is None and not first
        if video:
            # no command (a video): constant velocity, with a prior loose enough for the
            # starts and stops of a walk
            pred = constant_velocity(prev, self._velocity, cfg.video_sideways_carry)
            sigma = np.asarray(cfg.video_sigma)
        else:
            pred, sigma = cfg.motion.predict(prev, None if first else action)
        tracking_ok = True
        blocked_move = False
        stay = PlanarPose(prev.x_m, prev.y_m, prev.yaw_rad, pred.pitch_rad)  # a blocked move
        turned: PlanarPose | None = None  # a video frame's turn in place, from the pictures
        fit: PoseFit | None = None
        static = (
            cfg.visual_correction
            and action == Action.MOVE_FORWARD
            and self._last_gray is not None
            and _unchanged(self._last_gray, g_depth, cfg.static_tolerance)
        )
        if first or not cfg.visual_correction:
            if first and cfg.visual_correction and cfg.manhattan is not None:
                self._manhattan_prior(g_track, pred, sigma, cfg.manhattan)
            pose = pred
        elif static:
            # the picture did not change: the move was blocked (facing a bare wall this is
            # the only evidence there is; tracking would be lost and the prior walk on)
            pose = stay
        else:
            # a turn measured from the pictures is the prior that the features refine (or
            # the pose, when they cannot be tracked)
            pred, sigma = self._direct_turn(action, prev, pred, sigma, g_depth)
            if video:
                turned = self._video_turn(prev, pred, g_depth)
                if turned is not None:
                    pred = PlanarPose(pred.x_m, pred.y_m, turned.yaw_rad, pred.pitch_rad)
                    sigma = np.r_[sigma[:2], cfg.video_turn_sigma_rad]
            if cfg.manhattan is not None:
                # last: an absolute heading overrides the relative ones
                pred, sigma = self._manhattan_prior(g_track, pred, sigma, cfg.manhattan)
            fit = self._track_active(feats, pred, sigma, prev, action, video)
            relocalised = False
            if fit is None:
                fit = self._relocalise(feats, pred, g_depth, sigma, action)
                relocalised = fit is not None
                if relocalised:
                    self._relocs += 1
            if fit is None:
                tracking_ok = False
                blocked_move = self._only_shifted(action, g_depth, cfg.lost_blocked_tolerance)
                pose = stay if blocked_move else turned if turned is not None else pred
            elif not relocalised and self._only_shifted(
                action, g_depth, cfg.tracked_blocked_tolerance, cfg.tracked_blocked_ratio
            ):
                # tracked, but the picture only shifted: blocked (with the fit's heading, as
                # a bump turns the robot a little)
                blocked_move = True
                pose = PlanarPose(prev.x_m, prev.y_m, fit.pose.yaw_rad, fit.pose.pitch_rad)
            else:
                pose = fit.pose
        if tracking_ok:
            self._lost_run = 0
            self._lost_var = np.zeros(3)
        else:
            self._lost_run += 1
            # the prediction walks on: its uncertainty adds up, and a forward move may as
            # well have been blocked (half a step either way)
            blocked = (
                cfg.motion.forward_m / 2
                if action == Action.MOVE_FORWARD and not blocked_move
                else 0.0
            )
            self._lost_var = self._lost_var + sigma**2 + np.array([blocked**2, 0.0, 0.0])
            self._lost += 1
        self._pose = pose
        if tracking_ok or turned is not None:
            # (lost: coast on the last good velocity, unless the pictures showed the turn)
            self._velocity = prev.delta_to(pose)
        self._last_gray = g_depth
        view = View(frame.index, pose, g_depth, feats)
        T_world_cam = pose.T_world_cam(self._h)

        depth = None if static else self._dense.depth(view, self._source_candidates(), video)
        confirmed = (
            self._kf_depth.confirmed(
                self._active, depth[0], depth[1], T_world_cam, cfg.confirm_tolerance
            )
            if depth is not None and tracking_ok
            else None
        )
        new_kf = first or (not static and self._needs_keyframe(fit, tracking_ok, len(feats)))
        if new_kf:
            kf = self._add_keyframe(view, depth)
            before = kf.view.pose
            if cfg.loop_closure and cfg.visual_correction and not first and self._close_loop(kf):
                # the recent views (sweep sources) move with the corrected keyframe; those
                # that are keyframes were moved by the optimiser already
                in_graph = {id(k.view) for k in self._keyframes.values()}
                for v in self._recent:
                    if id(v) not in in_graph:
                        rel = before.delta_to(v.pose)
                        moved_v = kf.view.pose.moved(*rel)
                        v.pose = PlanarPose(
                            moved_v.x_m, moved_v.y_m, moved_v.yaw_rad, v.pose.pitch_rad
                        )
                self._pose = kf.view.pose
                pose = self._pose
                T_world_cam = pose.T_world_cam(self._h)
        elif depth is not None and self._active is not None and tracking_ok:
            self._kf_depth.fuse(self._active, depth[0], depth[1], T_world_cam)
        self._recent.append(view)

        point_map = None
        if depth is not None:
            d, q = self._dense.snap_to_floor(depth[0], T_world_cam), depth[1]
            self._depth_frames += 1
            pts = self._rays_z1 * np.where(np.isfinite(d), d, 0.0)[..., None]
            conf = np.where(np.isfinite(d) & (d < cfg.max_depth_m), confidence(q), 0.0)
            if cfg.confirm_depth:
                # unconfirmed depths stay just below the maps' threshold
                cap = CONFIDENCE_THRESHOLD - 0.1
                conf = np.where(
                    confirmed if confirmed is not None else False, conf, np.minimum(conf, cap)
                )
            point_map = PointMap(pts.astype(np.float32), conf.astype(np.float32), self._stride)
        moved = not (static or blocked_move)
        if action == Action.MOVE_FORWARD and cfg.visual_correction and tracking_ok and not first:
            moved = moved and math.hypot(pose.x_m - prev.x_m, pose.y_m - prev.y_m) > 0.1
        return GeometryEstimate(
            frame.index, T_world_cam, new_kf, point_map, 0.0, tracking_ok, moved
        )

    def _manhattan_prior(
        self, gray: np.ndarray, pred: PlanarPose, sigma: np.ndarray, mc: ManhattanConfig
    ) -> tuple[PlanarPose, np.ndarray]:
        """pred with the heading that the view's square lines give, and a yaw sigma of
        mc.sigma_rad, when they give one within mc.gate_rad of pred's (else pred and sigma
        unchanged). The first reading fixes the building's orientation in the map frame."""
        reading = manhattan_reading(gray, self._K_track, pred.pitch_rad, mc)
        if reading is None:
            return pred, sigma
        if self._alpha is None:
            self._alpha = building_orientation(reading, pred.yaw_rad)
            return pred, sigma
        yaw = gated_yaw(self._alpha, reading, pred.yaw_rad, mc)
        if yaw is None:
            return pred, sigma
        self._manhattan_frames += 1
        out = np.array(sigma, dtype=float)
        out[2] = min(out[2], mc.sigma_rad)
        return PlanarPose(pred.x_m, pred.y_m, yaw, pred.pitch_rad), out

    def _only_shifted(
        self, action: Action | None, gray: np.ndarray, tolerance: float, ratio: float = 0.0
    ) -> bool:
        """Whether a forward move left the picture merely shifted (it was blocked)."""
        return (
            action == Action.MOVE_FORWARD
            and self._last_gray is not None
            and _unchanged_but_shifted(self._last_gray, gray, tolerance, ratio)
        )

    def _direct_turn(
        self,
        action: Action | None,
        prev: PlanarPose,
        pred: PlanarPose,
        sigma: np.ndarray,
        gray: np.ndarray,
    ) -> tuple[PlanarPose, np.ndarray]:
        """A turn's predicted pose and sigmas (forward m, left m, yaw rad) with the yaw that
        aligns the last picture with this one, or pred and sigma unchanged when that cannot
        be told. A bare wall has too few features to track but still fixes a turn, and on
        tracked turns the pictures are closer to the truth than the features' fit (0.22
        against 0.52 deg rms over 225 turns of scenes 0 and 2)."""
        cfg = self.config
        if (
            not cfg.direct.enabled
            or action not in (Action.TURN_LEFT, Action.TURN_RIGHT)
            or self._last_gray is None
        ):
            return pred, sigma
        yaw = self._measured_yaw(prev, pred, float(sigma[2]), gray)
        if yaw is None:
            return pred, sigma
        return PlanarPose(pred.x_m, pred.y_m, yaw, pred.pitch_rad), np.r_[
            sigma[:2], cfg.direct.sigma_rad
        ]

    def _measured_yaw(
        self, prev: PlanarPose, pred: PlanarPose, sigma_rad: float, gray: np.ndarray
    ) -> float | None:
        """The heading (radians) that aligns the last picture with this one, searched around
        pred's turn within sigma_rad (see direct.turn_yaw), or None when the pictures cannot
        tell."""
        assert self._last_gray is not None
        found = turn_yaw(
            self._last_gray,
            gray,
            self._K_depth,
            prev.pitch_rad,
            prev.delta_to(pred)[2],
            sigma_rad,
            self.config.direct,
        )
        if found is None:
            return None
        self._direct_turns += 1
        return wrap(prev.yaw_rad + found.dyaw_rad)

    def _video_turn(
        self, prev: PlanarPose, pred: PlanarPose, gray: np.ndarray
    ) -> PlanarPose | None:
        """A video frame (no command): the pose turned in place by the yaw that aligns the
        last picture with this one (searched around pred's), or None when the pictures do
        not show a turn in place (walking, too little texture). It is the yaw prior that
        the features refine, and the pose when they cannot be tracked: at the starts and
        stops of a look-around the constant velocity is off by a whole turn rate, and a
        spin lost over a bare wall coasted on after it had turned back (57 deg of heading
        and 1.5 m of walk in ten frames of one tour)."""
        cfg = self.config
        if not cfg.direct.enabled or self._last_gray is None:
            return None
        yaw = self._measured_yaw(prev, pred, cfg.video_sigma[2], gray)
        return None if yaw is None else PlanarPose(prev.x_m, prev.y_m, yaw, pred.pitch_rad)

    def _source_candidates(self) -> list[View]:
        """Views a new frame may be swept against: the recent ones and the last keyframes."""
        return list(self._recent) + [k.view for k in list(self._keyframes.values())[-20:]]

    # -- tracking -------------------------------------------------------------------------
    def _project_keyframe(self, kf: Keyframe, pose: PlanarPose) -> np.ndarray:
        """Where the keyframe's features should appear from pose (tracking pixels)."""
        K = self._K_track
        d = np.where(
            np.isfinite(kf.feature_depth_m), kf.feature_depth_m, self.config.default_depth_m
        )
        x1 = np.c_[kf.features.uv, np.ones(len(kf.features))] @ np.linalg.inv(K).T
        P = x1 * d[:, None]
        T = np.linalg.solve(pose.T_world_cam(self._h), kf.view.pose.T_world_cam(self._h))
        Pc = P @ T[:3, :3].T + T[:3, 3]
        z = Pc[:, 2]
        uv = np.full((len(P), 2), np.nan)
        ok = z > 0.05
        uv[ok] = Pc[ok, :2] / z[ok, None] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        return uv

    def _matches(
        self, kf: Keyframe, i: np.ndarray, cur: Features, j: np.ndarray, floor: bool = False
    ) -> MatchSet:
        """Matches with the keyframe's depths; floor=True gives features without a depth the
        depth at which their ray meets the floor (if it does within floor_hypothesis_m)."""
        T = kf.view.pose.T_world_cam(self._h)
        uv = kf.features.uv[i].astype(np.float64)
        depth = kf.feature_depth_m[i].copy()
        hyp = np.zeros(len(i), bool)
        if floor:
            rays = np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(self._K_track).T
            down = -(rays @ T[:3, :3].T)[:, 2]  # world-z drop per unit of camera z
            with np.errstate(divide="ignore", invalid="ignore"):
                d_floor = np.where(down > 1e-3, self._h / down, np.inf)
            hyp = ~np.isfinite(depth) & (d_floor < self.config.floor_hypothesis_m)
            depth[hyp] = d_floor[hyp]
        return MatchSet(T, uv, depth, cur.uv[j].astype(np.float64), self._K_track, hyp)

    def _track_active(
        self,
        feats: Features,
        pred: PlanarPose,
        sigma: np.ndarray,
        prev: PlanarPose,
        action: Action | None,
        video: bool = False,
    ) -> PoseFit | None:
        kf = self._active
        cfg = self.config
        if kf is None or len(feats) < cfg.min_inliers:
            return None
        radius = cfg.guided_radius_px if self._lost_run == 0 else cfg.lost_radius_px
        if video:
            radius = max(radius, cfg.video_radius_px)
        i, j = match_guided(
            kf.features, self._project_keyframe(kf, pred), feats, radius, cfg.features.max_hamming
        )
        if len(i) < cfg.min_inliers:
            return None
        starts = [pred]
        if action == Action.MOVE_FORWARD or video:
            starts.append(PlanarPose(prev.x_m, prev.y_m, prev.yaw_rad, pred.pitch_rad))
        if self._lost_run > 0:
            sigma = np.sqrt(sigma**2 + self._lost_var)
        # the floor hypothesis is biased (whatever stands on the floor is nearer than the
        # floor behind it), so it only stands in while the keyframe has few depths
        few = int(np.isfinite(kf.feature_depth_m[i]).sum()) < cfg.min_depth_matches
        fit = fit_planar_pose(
            self._matches(kf, i, feats, j, floor=few),
            self._h,
            pred.pitch_rad,
            pred,
            sigma,
            starts,
            cfg.solver,
        )
        if fit.inlier_count < cfg.min_inliers:
            return None
        if self._lost_run > 0 and fit.inlier_count < cfg.attach_inlier_ratio * len(i):
            return None
        if not self._commanded_allows(pred, fit.pose, sigma, action):
            return None
        self._last_match_frac = fit.inlier_count / max(len(kf.features), 1)
        return fit

    def _commanded_allows(
        self, pred: PlanarPose, pose: PlanarPose, sigma: np.ndarray, action: Action | None
    ) -> bool:
        """Whether pose lies within motion_gate_sigmas of the prediction for action; without
        a command (a video) there is nothing to gate against."""
        cfg = self.config
        return action is None or cfg.motion.plausible(
            pred, pose, sigma, action, cfg.motion_gate_sigmas
        )

    def _needs_keyframe(self, fit: PoseFit | None, tracking_ok: bool, n_features: int) -> bool:
        cfg = self.config
        if not cfg.visual_correction:
            # dead reckoning: keyframes by view overlap with the active one
            kf = self._active
            if kf is None:
                return True
            a, b = kf.view.pose, self._pose
            return (
                abs(a.delta_to(b)[2]) > math.radians(35)
                or math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) > 0.75
            )
        if not tracking_ok:
            # the view has texture but shares too little with the keyframe (it was lost over
            # a bare wall and turned on): restart the chain here, at the predicted pose
            return n_features >= cfg.min_keyframe_features
        return fit is not None and self._last_match_frac < cfg.kf_match_frac

    # -- relocalisation and loops ---------------------------------------------------------
    def _candidates(
        self, desc: np.ndarray, near: PlanarPose | None, exclude: set[int]
    ) -> list[Keyframe]:
        cfg = self.config
        kfs = [k for k in self._keyframes.values() if k.id not in exclude]
        if near is not None:
            kfs = [
                k
                for k in kfs
                if math.hypot(k.view.pose.x_m - near.x_m, k.view.pose.y_m - near.y_m)
                < cfg.loop_radius_m
            ]
        kfs.sort(key=lambda k: -float(k.descriptor @ desc))
        return kfs[: cfg.retrieval_candidates]

    def _verify(self, kf: Keyframe, feats: Features, guess: PlanarPose) -> PoseFit | None:
        """Geometric verification of a retrieved keyframe: global matches, then a planar
        pose fitted to those with depth; accepted when enough matches are inliers."""
        cfg = self.config
        i, j = match_global(kf.features, feats, cfg.features.max_hamming, cfg.features.ratio)
        known = np.isfinite(kf.feature_depth_m[i])
        i, j = i[known], j[known]
        if len(i) < max(cfg.min_inliers, cfg.loop_match_frac * len(kf.features)):
            return None
        wide = np.array([0.75, 0.75, 0.6])
        # around the guess, and around the keyframe itself: after a loss (or a video's
        # coasting prediction) the guess may be far off, the retrieved view is near by
        # construction
        at_kf = PlanarPose(
            kf.view.pose.x_m, kf.view.pose.y_m, kf.view.pose.yaw_rad, guess.pitch_rad
        )
        starts = [
            PlanarPose(p.x_m, p.y_m, p.yaw_rad + a, guess.pitch_rad)
            for p in (guess, at_kf)
            for a in (0.0, -0.5, 0.5)
        ]
        fit = fit_planar_pose(
            self._matches(kf, i, feats, j),
            self._h,
            guess.pitch_rad,
            guess,
            wide,
            starts,
            cfg.solver,
        )
        if fit.inlier_count < cfg.min_inliers or fit.inlier_count < cfg.attach_inlier_ratio * len(
            i
        ):
            return None
        return fit

    def _relocalise(
        self,
        feats: Features,
        pred: PlanarPose,
        gray: np.ndarray,
        sigma: np.ndarray,
        action: Action | None,
    ) -> PoseFit | None:
        """The first retrieved keyframe whose verified pose the prediction allows (its
        sigmas widened by the uncertainty gathered while lost and the drift allowance).
        Without a command (a video) the prediction is only constant velocity and does not
        gate."""
        cfg = self.config
        if not self._keyframes or len(feats) < cfg.min_inliers:
            return None
        gate = np.sqrt(sigma**2 + self._lost_var + np.asarray(cfg.reloc_drift_sigma) ** 2)
        desc = global_descriptor(gray)
        for kf in self._candidates(desc, None, set()):
            fit = self._verify(kf, feats, pred)
            if fit is None or not self._commanded_allows(pred, fit.pose, gate, action):
                continue
            self._active = kf
            self._last_match_frac = fit.inlier_count / max(len(kf.features), 1)
            return fit
        return None

    def _close_loop(self, kf: Keyframe) -> bool:
        cfg = self.config
        recent = {k for k in self._keyframes if k > kf.id - cfg.loop_min_gap}
        for cand in self._candidates(kf.descriptor, kf.view.pose, recent):
            fit = self._verify(cand, kf.features, kf.view.pose)
            if fit is None:
                continue
            self._graph.add_loop(cand.id, kf.id, cand.view.pose, fit.pose)
            optimised = self._graph.optimize()
            for kid, p in optimised.items():
                k = self._keyframes.get(kid)
                if k is not None:
                    k.view.pose = PlanarPose(p.x_m, p.y_m, p.yaw_rad, k.view.pose.pitch_rad)
            return True
        return False

    # -- keyframes and depth ------------------------------------------------------------
    def _add_keyframe(self, view: View, depth: tuple[np.ndarray, np.ndarray] | None) -> Keyframe:
        kf = self._kf_depth.new(self._kf_made, view, depth, self._steps_since_kf)
        self._kf_made += 1
        prev = self._active
        self._graph.add_node(kf.id, view.pose)
        if prev is not None and prev.id in self._graph:
            self._graph.add_odometry(
                prev.id, kf.id, prev.view.pose, view.pose, self._steps_since_kf
            )
        self._keyframes[kf.id] = kf
        while len(self._keyframes) > self.config.max_keyframes:
            del self._keyframes[min(self._keyframes)]
        self._active = kf
        self._steps_since_kf = 0
        self._last_match_frac = 1.0
        return kf
