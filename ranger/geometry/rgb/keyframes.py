"""Views and keyframes of the RGB-only SLAM, and the keyframes' fused depth.

A keyframe keeps its ORB features, a retrieval descriptor and a dense depth map that every
frame tracked against it refines (a running confidence-weighted average, with depths that
disagree by more than 10% voting the old value down); its features take their depth from
that map, which is what tracking uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ranger.geometry.rgb.features import Features
from ranger.geometry.rgb.planar import PlanarPose


@dataclass(eq=False)
class View:
    """One processed frame: index, (mutable: loop closures move it) pose, grey image at the
    depth resolution (float32) and features at the tracking resolution."""

    index: int
    pose: PlanarPose
    gray: np.ndarray
    features: Features


@dataclass(eq=False)
class Keyframe:
    """A SLAM-internal keyframe (mutable: the pose graph moves it, frames refine its depth)."""

    id: int
    view: View
    descriptor: np.ndarray
    depth_m: np.ndarray  # fused dense depth at the depth resolution (NaN: unknown)
    weight: np.ndarray
    steps_since_previous: int = 0
    feature_depth_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def features(self) -> Features:
        return self.view.features


def global_descriptor(gray: np.ndarray) -> np.ndarray:
    """A tiny blurred image, zero-mean and unit-norm (PTAM-style relocalisation descriptor)."""
    tiny = cv2.resize(gray, (40, 30), interpolation=cv2.INTER_AREA).astype(np.float32)
    v = cv2.GaussianBlur(tiny, (5, 5), 1.0).ravel().astype(np.float64)
    v -= v.mean()
    return v / max(float(np.linalg.norm(v)), 1e-6)


class KeyframeDepth:
    """Moves depth maps between views (depth resolution) and keeps keyframes' fused depth.

    Args:
        K_depth: intrinsics at the depth resolution.
        rays_z1: (h, w, 3) pixel rays with z = 1 at the depth resolution.
        track_width_px: width of the tracking resolution (feature pixels).
        camera_height_m: the camera's height (poses put the camera there).
        min_quality: depths of lower quality are ignored.
    """

    def __init__(
        self,
        K_depth: np.ndarray,
        rays_z1: np.ndarray,
        track_width_px: int,
        camera_height_m: float,
        min_quality: float,
    ) -> None:
        self._K = K_depth
        self._rays = rays_z1
        self._track_w = track_width_px
        self._h = camera_height_m
        self._q = min_quality

    def new(
        self, kf_id: int, view: View, depth: tuple[np.ndarray, np.ndarray] | None, steps: int
    ) -> Keyframe:
        """A keyframe of view, its depth map seeded with the view's own depth."""
        h, w = view.gray.shape
        kf = Keyframe(
            kf_id,
            view,
            global_descriptor(view.gray),
            np.full((h, w), np.nan, np.float32),
            np.zeros((h, w), np.float32),
            steps,
        )
        if depth is not None:
            d, q = depth
            good = np.isfinite(d) & (q >= self._q)
            kf.depth_m[good] = d[good]
            kf.weight[good] = q[good]
        self.sample_features(kf)
        return kf

    def sample_features(self, kf: Keyframe) -> None:
        """The keyframe's feature depths from its fused depth map (NaN where unknown)."""
        h, w = kf.depth_m.shape
        sx = w / self._track_w
        u = np.clip((kf.features.uv[:, 0] * sx).astype(int), 0, w - 1)
        v = np.clip((kf.features.uv[:, 1] * sx).astype(int), 0, h - 1)
        d = kf.depth_m[v, u].astype(np.float64)
        d[kf.weight[v, u] < self._q] = np.nan
        kf.feature_depth_m = d

    def into(
        self, kf: Keyframe, d: np.ndarray, good: np.ndarray, T_world_cam: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (flat indices into d) of the good depths of a view at T_world_cam that land
        in the keyframe, their keyframe pixel (u, v) and depth there."""
        idx = np.flatnonzero(good)
        P = self._rays.reshape(-1, 3)[idx] * d.ravel()[idx][:, None]
        T = np.linalg.solve(kf.view.pose.T_world_cam(self._h), T_world_cam)
        Pk = P @ T[:3, :3].T + T[:3, 3]
        z = Pk[:, 2]
        K = self._K
        h, w = kf.depth_m.shape
        ok = z > 0.1
        zs = np.where(ok, z, 1.0)
        u = np.round(K[0, 0] * Pk[:, 0] / zs + K[0, 2] - 0.5).astype(int)
        v = np.round(K[1, 1] * Pk[:, 1] / zs + K[1, 2] - 0.5).astype(int)
        ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
        return idx[ok], u[ok], v[ok], z[ok]

    def confirmed(
        self,
        kf: Keyframe | None,
        d: np.ndarray,
        q: np.ndarray,
        T_world_cam: np.ndarray,
        tolerance: float,
    ) -> np.ndarray:
        """Pixels whose depth agrees (within tolerance) with the keyframe's fused depth, an
        estimate from other views: two independent sweeps rarely agree on a wrong depth."""
        out = np.zeros(d.shape, bool)
        if kf is None:
            return out
        good = np.isfinite(d) & (q >= self._q)
        idx, u, v, z = self.into(kf, d, good, T_world_cam)
        D, W = kf.depth_m[v, u], kf.weight[v, u]
        with np.errstate(invalid="ignore"):
            agree = (self._q <= W) & (np.abs(z - D) < tolerance * D)
        out.ravel()[idx[agree]] = True
        return out

    def fuse(self, kf: Keyframe, d: np.ndarray, q: np.ndarray, T_world_cam: np.ndarray) -> None:
        """Running confidence-weighted average of a view's depth in the keyframe."""
        good = np.isfinite(d) & (q >= self._q)
        if not good.any():
            return
        idx, u, v, zq = self.into(kf, d, good, T_world_cam)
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
        self.sample_features(kf)
