"""A 2D "laser scan" from a floor mask: where, in each image column, the floor ends.

Monocular depth needs texture and a baseline: untextured walls give none, and turning in
place (how every search starts) gives none at all, so an RGB-only obstacle map misses the
walls the robot then walks into. The floor is known (the camera's height above it is), and
whatever stands on the floor hides it: the ray through the top of the floor seen from the
image's bottom edge up, in each column, meets the floor where the first obstacle stands.
Up to there the floor is free; the end is an obstacle's foot. Nothing here needs depth, so
it works while turning and in front of bare walls.

It is wrong where the floor mask is (a segmenter's boundary error moves the end along the
ray, more so far away), where something overhangs free floor (a table top over its legs:
the scan sees under it), and by the pose error of the frame. The grid therefore counts an
end as an obstacle only when it was seen there at least min_hits times and at least half as
often as scans passed through the cell (GridConfig.floor_min_hits,
OccupancyGrids.integrate_floor_scan).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ranger.camera import CameraIntrinsics


@dataclass(frozen=True)
class FloorScanConfig:
    """enabled: scan every frame (needs a floor segmenter); column_stride_px: one ray every
    this many image columns; max_range_m: horizontal range (meters) believed, beyond it the
    ray is free up to this range and ends without an obstacle; min_floor_px: a column's floor
    run from the image's bottom edge must be at least this tall (pixels) to count."""

    enabled: bool = False
    column_stride_px: int = 4
    max_range_m: float = 4.0
    min_floor_px: int = 3


@dataclass(frozen=True)
class FloorScan:
    """One frame's scan in the map frame, one ray per sampled image column, left to right:
    the camera's position (x, y, meters), where each ray ends on the floor (N, 2; meters),
    whether the column saw floor from the image's bottom edge up (N,) and whether its ray
    ended at an obstacle's foot (N,; False: free up to max_range_m or to the horizon)."""

    cam_xy: tuple[float, float]
    end_xy: np.ndarray
    valid: np.ndarray
    hit: np.ndarray


def floor_scan(
    floor_mask: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_cam: np.ndarray,
    floor_z_m: float,
    config: FloorScanConfig,
) -> FloorScan:
    """The scan of one floor mask ((H, W) bool at any resolution; it is sampled at the
    camera's). Columns whose bottom pixel is not floor (something right in front of the
    camera, below the image's view of the floor) give no ray: nothing is known of them."""
    mask = np.asarray(floor_mask, dtype=bool)
    H, W = mask.shape
    K = intrinsics
    cols_cam = np.arange(config.column_stride_px // 2, K.width, config.column_stride_px)
    cols = np.minimum(cols_cam * W // K.width, W - 1)
    m = mask[::-1, cols]  # row 0: the image's bottom edge
    notf = ~m
    run = np.where(notf.any(axis=0), notf.argmax(axis=0), H)  # floor rows from the bottom
    ok = run >= max(1, config.min_floor_px * H // K.height)
    hit = ok & (run < H)
    # the boundary between the last floor pixel and the next one up, in camera pixels
    v = (H - run) * (K.height / H)
    d = np.stack(
        [(cols_cam + 0.5 - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(len(cols_cam))], axis=1
    )
    ray = d @ T_world_cam[:3, :3].T
    cam = T_world_cam[:3, 3]
    down = ray[:, 2] < -1e-6
    t = np.where(down, (floor_z_m - cam[2]) / np.where(down, ray[:, 2], -1.0), np.inf)
    horiz = np.hypot(ray[:, 0], ray[:, 1])
    rng = t * horiz
    # at or above the horizon the floor has no end in sight: free up to max_range_m
    far = ~np.isfinite(rng) | (rng > config.max_range_m)
    hit &= ~far
    rng = np.where(far, config.max_range_m, rng)
    dirs = ray[:, :2] / np.maximum(horiz, 1e-9)[:, None]
    ends = cam[None, :2] + dirs * rng[:, None]
    ok &= horiz > 1e-6
    return FloorScan((float(cam[0]), float(cam[1])), ends, ok, hit & ok)
