"""Dense metric depth of a view: the sweep sources, their relative poses, the plane sweep,
the floor's scale and the floor prior."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from ranger.geometry.rgb.config import MIN_QUALITY, MonocularSlamConfig
from ranger.geometry.rgb.depth import plane_sweep
from ranger.geometry.rgb.features import match_global
from ranger.geometry.rgb.keyframes import View
from ranger.geometry.rgb.pose import MatchSet, fit_planar_pose
from ranger.geometry.rgb.scale import FloorScale


class DenseDepth:
    """Depth of views against earlier views, scaled to meters by the floor.

    Args:
        K_track / K_depth: intrinsics at the tracking and the depth resolution.
        rays_z1: (h, w, 3) pixel rays with z = 1 at the depth resolution.
        camera_height_m: the camera's height above the floor.
        scale: the map's running floor scale (updated here).
    """

    def __init__(
        self,
        config: MonocularSlamConfig,
        K_track: np.ndarray,
        K_depth: np.ndarray,
        rays_z1: np.ndarray,
        camera_height_m: float,
        scale: FloorScale,
    ) -> None:
        self.config = config
        self._K_track = K_track
        self._K_depth = K_depth
        self._rays_z1 = rays_z1
        self._h = camera_height_m
        self._scale = scale

    def snap_to_floor(self, depth: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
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

    def _sources(self, view: View, candidates: Iterable[View]) -> list[View]:
        """Earlier views with enough baseline and a similar viewing direction, best first."""
        cfg = self.config
        f0 = view.pose.T_world_cam(self._h)[:3, 2]
        scored = []
        seen: set[int] = set()
        for v in candidates:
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
        out: list[View] = []
        for _, v in scored:
            if all(math.hypot(v.pose.x_m - o.pose.x_m, v.pose.y_m - o.pose.y_m) > 0.1 for o in out):
                out.append(v)
            if len(out) == cfg.depth_sources:
                break
        return out

    def _relative_to_source(self, view: View, src: View) -> np.ndarray:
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

    def depth(
        self, view: View, candidates: Iterable[View], video: bool = False
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Metric depth and quality of a view, or None when none of the candidate views has a
        baseline to it. video: a frame without a motion prior (the floor's scale may be
        further off)."""
        srcs = self._sources(view, candidates)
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
        good = np.isfinite(d) & (q >= MIN_QUALITY) & ~res.on_floor
        s = None
        if good.sum() >= self.config.floor.min_inliers:
            pts = self._rays_z1[good] * d[good][:, None]
            z = (pts @ T_world_ref[:3, :3].T)[:, 2] + T_world_ref[2, 3]
            s = self._scale.observe(T_world_ref[2, 3], z, video)
        # this frame's own floor fixes its scale; without one the map's recent median does.
        # Depth errors would otherwise compound: a short baseline gives shallow depth, which
        # gives the next step a short translation, and so on.
        d = np.where(res.on_floor, d * run, d * (s if s is not None else run))
        return d.astype(np.float32), q
