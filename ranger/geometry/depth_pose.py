"""Geometry from a depth image and a camera pose per frame (RGB-D + pose).

Two sources feed it: the simulator's ground truth (the privileged baseline, privileged.py)
and a robot's own depth camera and odometry (a bridge that serves them, e.g. the HTTP robot
bridge). Keyframes are added when fewer than kf_match_frac of the active keyframe's points
stay in view; a forward move that changed the position by less than 0.1 m counts as blocked.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.geometry.base import GeometryEstimate, PointMap


@runtime_checkable
class DepthPoseSource(Protocol):
    """Depth (meters, (H, W), NaN or inf where unknown) and T_world_cam (4x4, camera->world,
    z up, floor at camera_height_m below the camera at start) of a frame."""

    def depth_and_pose(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class DepthPoseGeometryConfig:
    """point_map_width: the point map is about this many pixels wide (stride = width // it);
    max_depth_m: farther points get zero confidence; kf_match_frac: new keyframe when fewer
    of the active keyframe's points stay in view."""

    point_map_width: int = 160
    max_depth_m: float = 6.0
    kf_match_frac: float = 0.333


class DepthPoseGeometry:
    """Point maps from depth, poses as given, keyframes by view overlap."""

    def __init__(
        self,
        source: DepthPoseSource,
        intrinsics: CameraIntrinsics,
        camera_height_m: float,
        config: DepthPoseGeometryConfig | None = None,
    ) -> None:
        self._source = source
        self._cfg = config or DepthPoseGeometryConfig()
        s = max(1, intrinsics.width // self._cfg.point_map_width)
        self._stride = s
        self._intr = intrinsics
        self._camera_height_m = camera_height_m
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
        return float(self._intr.in_image(pc).sum()) / len(pts)

    def track(self, frame: Frame, action: Action | None) -> GeometryEstimate:
        s = self._stride
        depth_full, T = self._source.depth_and_pose(frame)
        if depth_full.shape != (self._intr.height, self._intr.width):
            raise ValueError(
                f"depth image is {depth_full.shape[1]}x{depth_full.shape[0]}, the camera is {self._intr.width}x{self._intr.height}"
            )
        depth = depth_full[s // 2 :: s, s // 2 :: s][: self._rays.shape[0], : self._rays.shape[1]]
        finite = np.isfinite(depth) & (depth > 0) & (depth < self._cfg.max_depth_m)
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
        floor = float(T[2, 3]) - self._camera_height_m
        return GeometryEstimate(frame.index, T, is_kf, pm, floor, True, moved)
