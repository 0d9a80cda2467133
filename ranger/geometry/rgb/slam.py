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
from dataclasses import dataclass, field

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.geometry.base import CONFIDENCE_THRESHOLD, GeometryEstimate, PointMap
from ranger.geometry.rgb.depth import PlaneSweepConfig, plane_sweep
from ranger.geometry.rgb.features import (
    FeatureConfig,
    Features,
    OrbExtractor,
    match_global,
    match_guided,
)
from ranger.geometry.rgb.planar import MotionModel, PlanarPose
from ranger.geometry.rgb.pose import MatchSet, PoseFit, PoseSolverConfig, fit_planar_pose
from ranger.geometry.rgb.pose_graph import PoseGraph, PoseGraphConfig
from ranger.geometry.rgb.scale import FloorScale, FloorScaleConfig


@dataclass(frozen=True)
class MonocularSlamConfig:
    """RGB-only geometry settings.

    Attributes:
        tracking_width_px / depth_width_px: internal resolutions for features and depth.
        visual_correction: False gives dead reckoning (the commanded actions only; the
            ablation), with depth still from the plane sweep.
        loop_closure: look for loops on each new keyframe.
        kf_match_frac: new keyframe when fewer of the keyframe's features stay matched.
        loop_match_frac: a loop candidate needs this share of its features matched.
        attach_inlier_ratio: relocalisation / loop needs this share of matches as inliers.
        min_inliers: fewer inliers means tracking is lost for that frame.
        guided_radius_px: search radius around the predicted position (tracking pixels).
        default_depth_m: depth assumed for features without one, to predict where they go.
        floor_hypothesis_m: features without depth whose ray meets the floor nearer than
            this are tracked as floor points (metric from the camera height) while fewer
            than min_depth_matches matches have a depth.
        floor_snap: depths within this fraction of the floor's along their ray are put on
            the floor in the point maps (farther ones are dropped).
        static_tolerance: a forward move after which the image changed by less than this
            (mean absolute grey levels) was blocked.
        refine_sources: re-fit each plane-sweep pair's relative heading and baseline
            direction on the matches between the two views.
        confirm_depth / confirm_tolerance: only depths that agree with the active
            keyframe's fused depth get a confidence that reaches the maps.
        recent_views: earlier frames kept as plane-sweep sources.
        max_keyframes: bound on the keyframes kept (the oldest are dropped).
        min_keyframe_features: a lost frame with this many features starts a new keyframe.
        min/max_source_baseline_m, max_source_angle_rad: which views can give depth.
        depth_sources: views swept against per frame.
        max_depth_m: farther points get no confidence.
    """

    tracking_width_px: int = 320
    depth_width_px: int = 160
    visual_correction: bool = True
    loop_closure: bool = True
    kf_match_frac: float = 0.333
    loop_match_frac: float = 0.1
    attach_inlier_ratio: float = 0.3
    min_inliers: int = 20
    guided_radius_px: float = 30.0
    lost_radius_px: float = 80.0
    default_depth_m: float = 2.5
    floor_hypothesis_m: float = 3.0
    min_depth_matches: int = 30
    static_tolerance: float = 1.5
    floor_snap: float = 0.2
    confirm_depth: bool = True
    refine_sources: bool = True
    confirm_tolerance: float = 0.1
    recent_views: int = 30
    max_keyframes: int = 300
    min_source_baseline_m: float = 0.15
    max_source_baseline_m: float = 1.5
    max_source_angle_rad: float = math.radians(40.0)
    depth_sources: int = 2
    max_depth_m: float = 6.0
    min_keyframe_features: int = 100
    loop_min_gap: int = 8
    loop_radius_m: float = 3.0
    retrieval_candidates: int = 3
    features: FeatureConfig = field(default_factory=FeatureConfig)
    solver: PoseSolverConfig = field(default_factory=PoseSolverConfig)
    sweep: PlaneSweepConfig = field(default_factory=PlaneSweepConfig)
    floor: FloorScaleConfig = field(default_factory=FloorScaleConfig)
    graph: PoseGraphConfig = field(default_factory=PoseGraphConfig)
    motion: MotionModel = field(default_factory=MotionModel)


@dataclass(frozen=True)
class SlamStats:
    """Counters since reset: frames, keyframes made, frames with tracking lost,
    relocalisations, loop closures, frames with depth, current metric scale factor."""

    frames: int
    keyframes: int
    lost_frames: int
    relocalisations: int
    loop_closures: int
    depth_frames: int
    scale: float


#: quality (0-1) of a plane-sweep depth maps to confidence 1 + 2 q, so the maps' threshold
#: (MASt3R's 1.9) keeps depths of quality >= 0.45
def _confidence(quality: np.ndarray) -> np.ndarray:
    return (1.0 + 2.0 * quality).astype(np.float32)


_MIN_QUALITY = (CONFIDENCE_THRESHOLD - 1.0) / 2.0


@dataclass(eq=False)
class _View:
    index: int
    pose: PlanarPose
    gray: np.ndarray  # depth-resolution float32
    features: Features


@dataclass(eq=False)
class _Keyframe:
    """Mutable SLAM-internal keyframe record (poses change when the graph is optimised)."""

    id: int
    view: _View
    features: Features
    descriptor: np.ndarray
    depth_m: np.ndarray  # fused dense depth at depth resolution (NaN unknown)
    weight: np.ndarray
    steps_since_previous: int = 0
    feature_depth_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _unchanged(a: np.ndarray, b: np.ndarray, tolerance: float) -> bool:
    """Whether two grey images (0-255) show the same picture: mean absolute difference
    below tolerance grey levels."""
    return float(np.abs(a - b).mean()) < tolerance


def global_descriptor(gray: np.ndarray) -> np.ndarray:
    """A tiny blurred image, zero-mean and unit-norm (PTAM-style relocalisation descriptor)."""
    tiny = cv2.resize(gray, (40, 30), interpolation=cv2.INTER_AREA).astype(np.float32)
    v = cv2.GaussianBlur(tiny, (5, 5), 1.0).ravel().astype(np.float64)
    v -= v.mean()
    return v / max(float(np.linalg.norm(v)), 1e-6)


class MonocularSlam:
    """GeometryBackend from RGB alone (see the module docstring)."""

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        camera_height_m: float,
        config: MonocularSlamConfig | None = None,
    ) -> None:
        cfg = config or MonocularSlamConfig()
        self.config = cfg
        self._intr = intrinsics
        self._h = camera_height_m
        tw = min(cfg.tracking_width_px, intrinsics.width)
        self._track_size = (tw, round(intrinsics.height * tw / intrinsics.width))
        s = max(1, intrinsics.width // cfg.depth_width_px)
        self._stride = s
        self._depth_size = (intrinsics.width // s, intrinsics.height // s)
        self._K_track = intrinsics.scaled(*self._track_size).K
        self._K_depth = intrinsics.scaled(*self._depth_size).K
        rays = intrinsics.scaled(*self._depth_size).pixel_rays()
        w, h = self._depth_size
        self._rays_z1 = (rays / rays[:, 2:3]).reshape(h, w, 3)
        self._orb = OrbExtractor(cfg.features)
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        self._pose = PlanarPose()
        self._frames = 0
        self._keyframes: dict[int, _Keyframe] = {}
        self._active: _Keyframe | None = None
        self._recent: deque[_View] = deque(maxlen=self.config.recent_views)
        self._graph = PoseGraph(self.config.graph)
        self._scale = FloorScale(self._h, self.config.floor)
        self._lost_run = 0
        self._lost = 0
        self._relocs = 0
        self._depth_frames = 0
        self._kf_made = 0
        self._steps_since_kf = 0
        self._last_match_frac = 1.0
        self._last_gray: np.ndarray | None = None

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
        pred, sigma = cfg.motion.predict(prev, None if first else action)
        tracking_ok = True
        fit: PoseFit | None = None
        static = (
            cfg.visual_correction
            and action == Action.MOVE_FORWARD
            and self._last_gray is not None
            and _unchanged(self._last_gray, g_depth, cfg.static_tolerance)
        )
        if first or not cfg.visual_correction:
            pose = pred
        elif static:
            # the picture did not change: the move was blocked (facing a bare wall this is
            # the only evidence there is; tracking would be lost and the prior walk on)
            pose = PlanarPose(prev.x_m, prev.y_m, prev.yaw_rad, pred.pitch_rad)
        else:
            fit = self._track_active(feats, pred, sigma, prev, action)
            if fit is None:
                fit = self._relocalise(feats, pred, g_depth)
                if fit is not None:
                    self._relocs += 1
            if fit is None:
                tracking_ok = False
                pose = pred
            else:
                pose = fit.pose
        if tracking_ok:
            self._lost_run = 0
        else:
            self._lost_run += 1
            self._lost += 1
        self._pose = pose
        self._last_gray = g_depth
        view = _View(frame.index, pose, g_depth, feats)
        T_world_cam = pose.T_world_cam(self._h)

        depth = None if static else self._depth(view)
        confirmed = (
            self._confirmed(self._active, depth[0], depth[1], T_world_cam)
            if depth is not None and tracking_ok
            else None
        )
        new_kf = first or (not static and self._needs_keyframe(fit, tracking_ok, len(feats)))
        if new_kf:
            kf = self._add_keyframe(view, feats, depth)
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
            self._fuse(self._active, depth, T_world_cam)
        self._recent.append(view)

        point_map = None
        if depth is not None:
            d, q = self._snap_to_floor(depth[0], T_world_cam), depth[1]
            self._depth_frames += 1
            pts = self._rays_z1 * np.where(np.isfinite(d), d, 0.0)[..., None]
            conf = np.where(np.isfinite(d) & (d < cfg.max_depth_m), _confidence(q), 0.0)
            if cfg.confirm_depth:
                # unconfirmed depths stay just below the maps' threshold
                cap = CONFIDENCE_THRESHOLD - 0.1
                conf = np.where(
                    confirmed if confirmed is not None else False, conf, np.minimum(conf, cap)
                )
            point_map = PointMap(pts.astype(np.float32), conf.astype(np.float32), self._stride)
        moved = not static
        if action == Action.MOVE_FORWARD and cfg.visual_correction and tracking_ok and not first:
            moved = moved and math.hypot(pose.x_m - prev.x_m, pose.y_m - prev.y_m) > 0.1
        return GeometryEstimate(
            frame.index, T_world_cam, new_kf, point_map, 0.0, tracking_ok, moved
        )

    # -- tracking -------------------------------------------------------------------------
    def _project_keyframe(self, kf: _Keyframe, pose: PlanarPose) -> np.ndarray:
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
        self, kf: _Keyframe, i: np.ndarray, cur: Features, j: np.ndarray, floor: bool = False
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
    ) -> PoseFit | None:
        kf = self._active
        cfg = self.config
        if kf is None or len(feats) < cfg.min_inliers:
            return None
        radius = cfg.guided_radius_px if self._lost_run == 0 else cfg.lost_radius_px
        i, j = match_guided(
            kf.features, self._project_keyframe(kf, pred), feats, radius, cfg.features.max_hamming
        )
        if len(i) < cfg.min_inliers:
            return None
        starts = [pred]
        if action == Action.MOVE_FORWARD:
            starts.append(PlanarPose(prev.x_m, prev.y_m, prev.yaw_rad, pred.pitch_rad))
        if self._lost_run > 0:
            sigma = sigma + np.array([0.1, 0.1, 0.1]) * self._lost_run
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
        self._last_match_frac = fit.inlier_count / max(len(kf.features), 1)
        return fit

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
    ) -> list[_Keyframe]:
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

    def _verify(self, kf: _Keyframe, feats: Features, guess: PlanarPose) -> PoseFit | None:
        """Geometric verification of a retrieved keyframe: global matches, then a planar
        pose fitted to those with depth; accepted when enough matches are inliers."""
        cfg = self.config
        i, j = match_global(kf.features, feats, cfg.features.max_hamming, cfg.features.ratio)
        known = np.isfinite(kf.feature_depth_m[i])
        i, j = i[known], j[known]
        if len(i) < max(cfg.min_inliers, cfg.loop_match_frac * len(kf.features)):
            return None
        wide = np.array([0.75, 0.75, 0.6])
        starts = [guess] + [
            PlanarPose(guess.x_m, guess.y_m, guess.yaw_rad + a, guess.pitch_rad)
            for a in (-0.5, 0.5)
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

    def _relocalise(self, feats: Features, pred: PlanarPose, gray: np.ndarray) -> PoseFit | None:
        if not self._keyframes or len(feats) < self.config.min_inliers:
            return None
        desc = global_descriptor(gray)
        for kf in self._candidates(desc, None, set()):
            fit = self._verify(kf, feats, pred)
            if fit is not None:
                self._active = kf
                self._last_match_frac = fit.inlier_count / max(len(kf.features), 1)
                return fit
        return None

    def _close_loop(self, kf: _Keyframe) -> bool:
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
    def _add_keyframe(
        self, view: _View, feats: Features, depth: tuple[np.ndarray, np.ndarray] | None
    ) -> _Keyframe:
        h, w = view.gray.shape
        kf = _Keyframe(
            self._kf_made,
            view,
            feats,
            global_descriptor(view.gray),
            np.full((h, w), np.nan, np.float32),
            np.zeros((h, w), np.float32),
            self._steps_since_kf,
        )
        self._kf_made += 1
        if depth is not None:
            d, q = depth
            good = np.isfinite(d) & (q >= _MIN_QUALITY)
            kf.depth_m[good] = d[good]
            kf.weight[good] = q[good]
        self._sample_feature_depths(kf)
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

    def _sample_feature_depths(self, kf: _Keyframe) -> None:
        h, w = kf.depth_m.shape
        sx = w / self._track_size[0]
        u = np.clip((kf.features.uv[:, 0] * sx).astype(int), 0, w - 1)
        v = np.clip((kf.features.uv[:, 1] * sx).astype(int), 0, h - 1)
        d = kf.depth_m[v, u].astype(np.float64)
        d[kf.weight[v, u] < _MIN_QUALITY] = np.nan
        kf.feature_depth_m = d

    def _into_keyframe(
        self, kf: _Keyframe, d: np.ndarray, good: np.ndarray, T_world_cam: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (flat indices into d) of the good depths that land in the keyframe, their
        keyframe pixel (u, v) and depth there."""
        idx = np.flatnonzero(good)
        P = self._rays_z1.reshape(-1, 3)[idx] * d.ravel()[idx][:, None]
        T = np.linalg.solve(kf.view.pose.T_world_cam(self._h), T_world_cam)
        Pk = P @ T[:3, :3].T + T[:3, 3]
        z = Pk[:, 2]
        K = self._K_depth
        h, w = kf.depth_m.shape
        ok = z > 0.1
        zs = np.where(ok, z, 1.0)
        u = np.round(K[0, 0] * Pk[:, 0] / zs + K[0, 2] - 0.5).astype(int)
        v = np.round(K[1, 1] * Pk[:, 1] / zs + K[1, 2] - 0.5).astype(int)
        ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
        return idx[ok], u[ok], v[ok], z[ok]

    def _confirmed(
        self, kf: _Keyframe | None, d: np.ndarray, q: np.ndarray, T_world_cam: np.ndarray
    ) -> np.ndarray:
        """Pixels whose depth agrees (within confirm_tolerance) with the keyframe's fused
        depth, an estimate from other views: two independent sweeps rarely agree on a
        wrong depth."""
        out = np.zeros(d.shape, bool)
        if kf is None:
            return out
        good = np.isfinite(d) & (q >= _MIN_QUALITY)
        idx, u, v, z = self._into_keyframe(kf, d, good, T_world_cam)
        D, W = kf.depth_m[v, u], kf.weight[v, u]
        with np.errstate(invalid="ignore"):
            agree = (W >= _MIN_QUALITY) & (np.abs(z - D) < self.config.confirm_tolerance * D)
        out.ravel()[idx[agree]] = True
        return out

    def _fuse(
        self, kf: _Keyframe, depth: tuple[np.ndarray, np.ndarray], T_world_cam: np.ndarray
    ) -> None:
        """Running confidence-weighted average of this frame's depth in the keyframe."""
        d, q = depth
        good = np.isfinite(d) & (q >= _MIN_QUALITY)
        if not good.any():
            return
        idx, u, v, zq = self._into_keyframe(kf, d, good, T_world_cam)
        qq = q.ravel()[idx]
        h, w = kf.depth_m.shape
        order = np.argsort(-zq)  # the nearest point of a cell is written last and wins
        u, v, zq, qq = u[order], v[order], zq[order], qq[order]
        new_d = np.full((h, w), np.nan, np.float32)
        new_w = np.zeros((h, w), np.float32)
        new_d[v, u] = zq
        new_w[v, u] = qq
        has = new_w > 0
        D, W = kf.depth_m, kf.weight
        empty = has & (W <= 0)
        agree = has & (W > 0) & (np.abs(new_d - D) < 0.1 * np.where(np.isfinite(D), D, 1.0))
        clash = has & (W > 0) & ~agree
        D[empty], W[empty] = new_d[empty], new_w[empty]
        D[agree] = (W[agree] * D[agree] + new_w[agree] * new_d[agree]) / (W[agree] + new_w[agree])
        W[agree] += new_w[agree]
        W[clash] -= 0.5 * new_w[clash]
        gone = clash & (W <= 0)
        D[gone], W[gone] = new_d[gone], new_w[gone]
        self._sample_feature_depths(kf)

    def _snap_to_floor(self, depth: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
        """Depths within floor_snap of where the pixel's ray meets the floor are put on the
        floor, and depths beyond the floor are dropped. The floor at the known camera height
        is the strongest prior there is: without it a 15% depth error at 3 m lifts a floor
        point 0.13 m, into the obstacle band."""
        down = -(self._rays_z1 @ T_world_cam[:3, :3].T)[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            d_floor = np.where(down > 1e-3, self._h / down, np.inf)
            ratio = depth / d_floor
        snap = self.config.floor_snap
        out = depth.copy()
        near_floor = np.isfinite(ratio) & (np.abs(ratio - 1.0) < snap)
        out[near_floor] = d_floor[near_floor]
        out[np.isfinite(ratio) & (ratio >= 1.0 + snap)] = np.nan
        return out

    def _sources(self, view: _View) -> list[_View]:
        """Earlier views with enough baseline and a similar viewing direction, best first."""
        cfg = self.config
        f0 = view.pose.T_world_cam(self._h)[:3, 2]
        cands = list(self._recent) + [k.view for k in list(self._keyframes.values())[-20:]]
        scored = []
        seen: set[int] = set()
        for v in cands:
            if v.index in seen or v.index == view.index:
                continue
            seen.add(v.index)
            b = math.hypot(v.pose.x_m - view.pose.x_m, v.pose.y_m - view.pose.y_m)
            if not cfg.min_source_baseline_m <= b <= cfg.max_source_baseline_m:
                continue
            f1 = v.pose.T_world_cam(self._h)[:3, 2]
            ang = math.acos(float(np.clip(f0 @ f1, -1.0, 1.0)))
            if ang > cfg.max_source_angle_rad:
                continue
            scored.append((min(b, 0.6) * math.cos(ang), v))
        scored.sort(key=lambda s: -s[0])
        out: list[_View] = []
        for _, v in scored:
            if all(math.hypot(v.pose.x_m - o.pose.x_m, v.pose.y_m - o.pose.y_m) > 0.1 for o in out):
                out.append(v)
            if len(out) == cfg.depth_sources:
                break
        return out

    def _relative_to_source(self, view: _View, src: _View) -> np.ndarray:
        """T_src_ref for the plane sweep: the tracked poses, with the relative heading and
        direction of travel re-fitted on matches between the two views (epipolar geometry
        needs no depth, and depth is only as good as the direction of the baseline; its
        length is fixed afterwards by the floor)."""
        T_src = src.pose.T_world_cam(self._h)
        T_ref = view.pose.T_world_cam(self._h)
        cfg = self.config
        if cfg.visual_correction and cfg.refine_sources:
            i, j = match_global(
                src.features, view.features, cfg.features.max_hamming, cfg.features.ratio
            )
            if len(i) >= cfg.min_inliers:
                m = MatchSet(
                    T_src,
                    src.features.uv[i].astype(np.float64),
                    np.full(len(i), np.nan),
                    view.features.uv[j].astype(np.float64),
                    self._K_track,
                )
                sigma = np.array([0.03, 0.03, math.radians(2.0)])
                fit = fit_planar_pose(
                    m, self._h, view.pose.pitch_rad, view.pose, sigma, [view.pose], cfg.solver
                )
                if fit.inlier_count >= max(cfg.min_inliers, cfg.attach_inlier_ratio * len(i)):
                    T_ref = fit.pose.T_world_cam(self._h)
        return np.linalg.solve(T_src, T_ref)

    def _depth(self, view: _View) -> tuple[np.ndarray, np.ndarray] | None:
        """Metric depth and quality of a view, or None when no earlier view has a baseline."""
        srcs = self._sources(view)
        if not srcs:
            return None
        T_world_ref = view.pose.T_world_cam(self._h)
        pairs = [(s.gray, self._relative_to_source(view, s)) for s in srcs]
        # floor z = 0 in the map: (-R[2, :]) . X_cam = camera height in this camera's frame,
        # tested at the height the tracked (not yet floor-scaled) baselines imply
        run = self._scale.scale
        floor = (-T_world_ref[2, :3].copy(), float(T_world_ref[2, 3]) / run)
        res = plane_sweep(view.gray, self._K_depth, pairs, self.config.sweep, floor)
        d, q = res.depth_m, res.quality
        # the scale comes from the floor the depths found, not the floor hypothesis
        good = np.isfinite(d) & (q >= _MIN_QUALITY) & ~res.on_floor
        s = None
        if good.sum() >= self.config.floor.min_inliers:
            pts = self._rays_z1[good] * d[good][:, None]
            z = (pts @ T_world_ref[:3, :3].T)[:, 2] + T_world_ref[2, 3]
            s = self._scale.observe(T_world_ref[2, 3], z)
        # this frame's own floor fixes its scale; without one the map's recent median does.
        # Depth errors would otherwise compound: a short baseline gives shallow depth, which
        # gives the next step a short translation, and so on.
        d = np.where(res.on_floor, d * run, d * (s if s is not None else run))
        return d.astype(np.float32), q
