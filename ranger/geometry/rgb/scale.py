"""Metric scale from the floor: a RANSAC plane through the lowest points, its normal fixed to
gravity (the camera pitch is known), and s = h_real / h_est (DESIGN.md section 1, step 2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FloorScaleConfig:
    """lowest_fraction: share of points (by height) the floor is fitted to; tolerance_m:
    inlier distance to the plane; min_inliers: fewer gives no estimate; history: scale
    estimates whose median is the map's scale; min_scale / max_scale: estimates outside are
    taken as a wrong floor (a bed or table top taken for the floor gives about 2) and
    dropped; the steps are metric to about 10% from the motion prior, so depth cannot be
    off by more than that window. video_min_scale / video_max_scale: the window for a
    video's frames, which have no motion prior: a tracked walk that starts after a pause
    comes out short, its sweeps' baselines and depths with it, and the next steps shorter
    still (0.3x in 20 frames of one tour), so a video's floor may call for any scale in
    this window; outside the narrow one it is only believed when it agrees within
    video_agree with the floor estimate before it, which was outside the narrow one too
    (one frame facing a bed top reads about 2.3)."""

    lowest_fraction: float = 0.2
    tolerance_m: float = 0.03
    min_inliers: int = 40
    iterations: int = 40
    history: int = 25
    min_scale: float = 0.65
    max_scale: float = 1.55
    video_min_scale: float = 0.33
    video_max_scale: float = 3.0
    video_agree: float = 0.15


def fit_floor_height(
    z_m: np.ndarray, config: FloorScaleConfig, rng: np.random.Generator
) -> float | None:
    """Height of the horizontal floor plane from point heights (world z), or None.

    RANSAC over the lowest fraction: each hypothesis is the height of one sampled point; the
    winner's inliers are averaged."""
    z = np.sort(np.asarray(z_m, dtype=np.float64)[np.isfinite(z_m)])
    n = max(int(len(z) * config.lowest_fraction), 0)
    if n < config.min_inliers:
        return None
    low = z[:n]
    cand = low[rng.integers(0, n, size=min(config.iterations, n))]
    counts = (np.abs(low[None, :] - cand[:, None]) < config.tolerance_m).sum(1)
    k = int(counts.argmax())
    if counts[k] < max(config.min_inliers, 0.3 * n):
        return None
    inl = low[np.abs(low - cand[k]) < config.tolerance_m]
    return float(inl.mean())


class FloorScale:
    """Running metric scale of the map: the median of recent per-frame floor estimates."""

    def __init__(self, camera_height_m: float, config: FloorScaleConfig, seed: int = 0) -> None:
        self._h = camera_height_m
        self._cfg = config
        self._rng = np.random.default_rng(seed)
        self._history: list[float] = []
        self._last_wide: float | None = None

    def reset(self) -> None:
        self._history.clear()
        self._last_wide = None

    @property
    def scale(self) -> float:
        """Multiply map-unit depths by this to get meters (1 until the floor was seen)."""
        return float(np.median(self._history)) if self._history else 1.0

    @property
    def estimates(self) -> int:
        return len(self._history)

    def observe(self, camera_z: float, points_z: np.ndarray, video: bool = False) -> float | None:
        """Add the estimate of one point cloud (unscaled heights in the map frame, camera at
        camera_z); returns that frame's scale or None when no floor was found (or its
        scale is not believed). video: a frame without a motion prior (see
        FloorScaleConfig)."""
        c = self._cfg
        floor = fit_floor_height(points_z, c, self._rng)
        if floor is None or camera_z - floor <= 1e-3:
            return None
        s = self._h / (camera_z - floor)
        if not c.min_scale <= s <= c.max_scale:
            last, self._last_wide = self._last_wide, s
            if not (
                video
                and c.video_min_scale <= s <= c.video_max_scale
                and last is not None
                and abs(s / last - 1.0) <= c.video_agree
            ):
                return None
        else:
            self._last_wide = None
        self._history.append(s)
        del self._history[: -c.history]
        return s
