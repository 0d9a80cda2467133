"""PRIVILEGED baseline geometry: the simulator's true pose and depth.

This is the L3MVN-style "RGB + depth + pose" setting used to prove mapping and planning;
it reads the simulator's privileged interface and must never be used on a real robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.envs.sim.env import SimPrivileged
from ranger.geometry.base import GeometryEstimate, PointMap


@dataclass(frozen=True)
class PrivilegedGeometryConfig:
    """point_map_width: the point map is about this many pixels wide (stride = width // it);
    max_depth_m: farther points get zero confidence; kf_match_frac: new keyframe when fewer
    of the active keyframe's points stay in view."""

    point_map_width: int = 160
    max_depth_m: float = 6.0
    kf_match_frac: float = 0.333


class PrivilegedGeometry:
    """True pose + depth; keyframes by the fraction of the keyframe's points still in view."""

    def __init__(
        self,
        privileged: SimPrivileged,
        intrinsics: CameraIntrinsics,
        config: PrivilegedGeometryConfig | None = None,
    ) -> None:
        self._priv = privileged
        self._cfg = config or PrivilegedGeometryConfig()
        s = max(1, intrinsics.width // self._cfg.point_map_width)
        self._stride = s
        self._intr = intrinsics
        small = intrinsics.scaled(intrinsics.width // s, intrinsics.height // s)
        self._rays = small.pixel_rays().reshape(small.height, small.width, 3)
        self._rays_z = self._rays[..., 2]
        self._kf_points: np.ndarray | None = None
        self._last_xy: tuple[float, float] | None = None

    def reset(self) -> None:
        self._kf_points = None
        self._last_xy = None

    def _overlap(self, T_world_cam: np.ndarray) -> float:
        pts = self._kf_points
        if pts is None or len(pts) == 0:
            return 0.0
        T_cam_world = np.linalg.inv(T_world_cam)
        pc = pts @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        z = pc[:, 2]
        ok = z > 0.1
        u = self._intr.fx * pc[ok, 0] / z[ok] + self._intr.cx
        v = self._intr.fy * pc[ok, 1] / z[ok] + self._intr.cy
        inside = (u >= 0) & (u < self._intr.width) & (v >= 0) & (v < self._intr.height)
        return float(inside.sum()) / len(pts)

    def track(self, frame: Frame, action: Action | None) -> GeometryEstimate:
        s = self._stride
        out = self._priv.render()
        T = self._priv.T_world_cam
        depth = out.depth_m[s // 2 :: s, s // 2 :: s][: self._rays.shape[0], : self._rays.shape[1]]
        finite = np.isfinite(depth) & (depth < self._cfg.max_depth_m)
        d = np.where(finite, depth, 0.0)
        points = (self._rays / self._rays_z[..., None]) * d[..., None]
        conf = np.where(finite, 3.0, 0.0).astype(np.float32)
        pm = PointMap(points.astype(np.float32), conf, s)
        is_kf = self._kf_points is None or self._overlap(T) < self._cfg.kf_match_frac
        if is_kf:
            wp = pm.confident_world_points(T)
            self._kf_points = wp[:: max(1, len(wp) // 400)]
        xy = (float(T[0, 3]), float(T[1, 3]))
        moved = True
        if action == Action.MOVE_FORWARD and self._last_xy is not None:
            moved = np.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1]) > 0.1
        self._last_xy = xy
        floor = float(T[2, 3]) - self._priv.world.config.agent.camera_height_m
        return GeometryEstimate(frame.index, T, is_kf, pm, floor, True, moved)
