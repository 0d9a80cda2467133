"""Pinhole camera model and camera poses (OpenCV camera axes, world z up)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; camera axes x right, y down, z forward (OpenCV)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, horizontal FOV in degrees."""
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if not 1.0 < hfov_deg < 179.0:
            raise ValueError(f"hfov_deg must be in (1, 179), got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera at another resolution."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(
            width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy
        )

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates (u, v) of (N, 3) camera-frame points in front (z > 0)."""
        z = points_cam[:, 2]
        return np.stack(
            [self.fx * points_cam[:, 0] / z + self.cx, self.fy * points_cam[:, 1] / z + self.cy],
            axis=1,
        )

    def in_image(self, points_cam: np.ndarray, min_depth_m: float = 0.1) -> np.ndarray:
        """(N,) whether each camera-frame point lies at least min_depth_m in front and
        projects inside the image."""
        ok = points_cam[:, 2] > min_depth_m
        out = np.zeros(len(points_cam), dtype=bool)
        uv = self.project(points_cam[ok])
        out[ok] = (
            (uv[:, 0] >= 0) & (uv[:, 0] < self.width) & (uv[:, 1] >= 0) & (uv[:, 1] < self.height)
        )
        return out

    def pixel_rays(self) -> np.ndarray:
        """(H*W, 3) unit ray directions in the camera frame, row-major over pixel centres."""
        u = (np.arange(self.width, dtype=np.float64) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) + 0.5 - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        d = np.stack([uu, vv, np.ones_like(uu)], axis=-1).reshape(-1, 3)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def T_world_cam_from_agent(
    x_m: float, y_m: float, yaw_rad: float, pitch_rad: float, height_m: float
) -> np.ndarray:
    """Camera pose (4x4, camera->world) of an agent on the floor plane.

    World frame: z up, floor at z=0. yaw is counter-clockwise from +x, pitch positive up.
    """
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    fx, fy, fz = cy * cp, sy * cp, sp
    forward = np.array([fx, fy, fz])
    right = np.array([sy, -cy, 0.0])
    # forward x right written out term for term as np.cross computes it (the same bits,
    # zero terms included): np.cross costs more than the rest of this function, and pose
    # solvers call it thousands of times a frame
    down = np.array([fy * 0.0 - fz * -cy, fz * sy - fx * 0.0, fx * -cy - fy * sy])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = right, down, forward
    T[:3, 3] = (x_m, y_m, height_m)
    return T
