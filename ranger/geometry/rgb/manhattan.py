"""Heading from the building's square corners (a Manhattan-world prior on yaw).

Homes are built square: walls, floor tiles, window frames, door frames, skirting boards and
most furniture edges run along two horizontal directions at right angles. A horizontal 3D
line of direction d seen by a camera of known pitch lies in the plane through the camera
centre and the segment's two rays, whose normal n gives d = n x up; the angle of d in the
camera's level frame is taken modulo 90 degrees. The lines of one view pile up at one such
angle psi, and with the building's orientation alpha (in the map frame), the camera's yaw
is alpha - psi modulo 90 degrees: an absolute heading that does not drift, where tracking
adds up small heading errors frame after frame (the dominant error of the RGB-only poses,
see docs/measurements.md).

Segments that may be vertical lines are left out (their plane holds the up axis), and so
are segments whose plane is nearly horizontal (lines at the camera's height: their
direction is ill-conditioned). A view gives a reading only when enough segment length
agrees within a small window; SLAM uses it as a tight yaw prior only within a gate of its
own prediction, so a room that is not square (or a view of a diagonal sofa) does not pull
the heading round, it only goes without the correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ranger.camera import T_world_cam_from_agent


@dataclass(frozen=True)
class ManhattanConfig:
    """min_length_px: shortest segment used (pixels of the image given); min_tilt_rad: a
    segment's plane must tilt at least this far from horizontal (lines near the camera's
    height are ill-conditioned); min_off_vertical_rad: and at least this far from vertical
    (it might be a vertical line); window_rad: readings pool the segments within this of
    the histogram's peak; min_support: share of all the segments' length that the peak's
    window must hold; min_length_sum_px: and the length it must hold at least; gate_rad: a
    reading moves the SLAM's heading only within this of its prediction; sigma_rad: the
    yaw prior it then gives (one standard deviation)."""

    min_length_px: float = 12.0
    min_tilt_rad: float = math.radians(4.0)
    min_off_vertical_rad: float = math.radians(8.0)
    window_rad: float = math.radians(2.0)
    min_support: float = 0.3
    min_length_sum_px: float = 120.0
    gate_rad: float = math.radians(8.0)
    sigma_rad: float = math.radians(0.7)


@dataclass(frozen=True)
class ManhattanReading:
    """psi_rad: the dominant line direction of a view modulo 90 degrees, in [0, pi/2),
    counterclockwise from the camera's right axis in its level frame; support: the share of
    the segments' length within the window; length_px: that length."""

    psi_rad: float
    support: float
    length_px: float


def _detector() -> cv2.LineSegmentDetector:
    return cv2.createLineSegmentDetector(cv2.LSD_REFINE_NONE)


def line_directions(
    gray: np.ndarray, K: np.ndarray, pitch_rad: float, config: ManhattanConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal directions (radians modulo pi/2, camera level frame) and lengths (pixels)
    of the segments of gray that can be horizontal 3D lines."""
    img = gray if gray.dtype == np.uint8 else np.clip(gray, 0, 255).astype(np.uint8)
    found = _detector().detect(img)[0]
    if found is None:
        return np.empty(0), np.empty(0)
    seg = found.reshape(-1, 4).astype(np.float64)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    seg, length = seg[length >= config.min_length_px], length[length >= config.min_length_px]
    if len(seg) == 0:
        return np.empty(0), np.empty(0)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    # camera -> level frame (X right, Y forward, Z up): the camera of an agent facing +Y
    R_level_cam = T_world_cam_from_agent(0.0, 0.0, math.pi / 2, pitch_rad, 0.0)[:3, :3]

    def level_rays(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=1)
        return rays @ R_level_cam.T

    n = np.cross(level_rays(seg[:, 0], seg[:, 1]), level_rays(seg[:, 2], seg[:, 3]))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    nz = np.abs(n[:, 2])
    ok = (nz > math.sin(config.min_off_vertical_rad)) & (nz < math.cos(config.min_tilt_rad))
    # d = n x up = (n_y, -n_x, 0)
    psi = np.mod(np.arctan2(-n[ok, 0], n[ok, 1]), math.pi / 2)
    return psi, length[ok]


def manhattan_reading(
    gray: np.ndarray, K: np.ndarray, pitch_rad: float, config: ManhattanConfig
) -> ManhattanReading | None:
    """The view's dominant direction modulo 90 degrees, or None when too little agrees."""
    psi, w = line_directions(gray, K, pitch_rad, config)
    total = float(w.sum())
    if total < config.min_length_sum_px:
        return None
    bins = 90
    hist = np.bincount((psi / (math.pi / 2) * bins).astype(int) % bins, weights=w, minlength=bins)
    half = max(1, round(config.window_rad / (math.pi / 2) * bins))
    kernel = np.ones(2 * half + 1)
    smooth = np.convolve(np.r_[hist[-half:], hist, hist[:half]], kernel, mode="valid")
    peak = (int(np.argmax(smooth)) + 0.5) / bins * (math.pi / 2)
    # refine: circular mean (period pi/2) of the segments within the window of the peak
    diff = np.angle(np.exp(4j * (psi - peak))) / 4
    near = np.abs(diff) <= config.window_rad
    held = float(w[near].sum())
    if held < config.min_length_sum_px or held < config.min_support * total:
        return None
    ref = peak + float(np.sum(w[near] * diff[near]) / held)
    return ManhattanReading(float(np.mod(ref, math.pi / 2)), held / total, held)


def wrap_quarter(a: float) -> float:
    """a reduced to (-pi/4, pi/4]."""
    return a - (math.pi / 2) * round(a / (math.pi / 2))


def manhattan_yaw(alpha_rad: float, reading: ManhattanReading, predicted_yaw_rad: float) -> float:
    """The camera yaw (map frame) that the reading gives for a building oriented at
    alpha_rad, of the four candidates 90 degrees apart the one nearest the prediction."""
    base = alpha_rad - reading.psi_rad
    return predicted_yaw_rad + wrap_quarter(base - predicted_yaw_rad)


def building_orientation(reading: ManhattanReading, yaw_rad: float) -> float:
    """The building's orientation alpha (map frame, modulo 90 degrees, in (-pi/4, pi/4])
    from a view's reading and the camera's yaw then."""
    return wrap_quarter(yaw_rad + reading.psi_rad)


def gated_yaw(
    alpha_rad: float, reading: ManhattanReading, predicted_yaw_rad: float, config: ManhattanConfig
) -> float | None:
    """The reading's yaw (manhattan_yaw) when it lies within config.gate_rad of the
    prediction, else None."""
    yaw = manhattan_yaw(alpha_rad, reading, predicted_yaw_rad)
    return yaw if abs(yaw - predicted_yaw_rad) <= config.gate_rad else None
