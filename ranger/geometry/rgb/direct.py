"""The yaw of an in-place turn from the pictures alone (direct photometric alignment).

Used on every turn as the prior that the features refine, and as the pose when they cannot
be tracked.

Facing a bare wall, ORB finds a handful of features or none, tracking is lost and the pose
used to take the commanded turn: in scene 0 ep 2 the first seven turns of the initial scan
were all lost and the heading was 7 degrees off before the robot had moved (the maps then
smear every wall by 7 degrees). A wall's faint texture still fixes a turn: a pure rotation
moves every pixel by the homography K R K^-1 whatever its depth, so the turn is the yaw that
best aligns the last picture with the current one (zero-mean normalised grey levels, which
ignore a change of exposure), searched over the prior's spread, coarse to fine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ranger.camera import T_world_cam_from_agent


@dataclass(frozen=True)
class DirectYawConfig:
    """enabled: measure every turn by aligning its pictures; search_sigmas: search the
    commanded turn +- this many of its sigmas; coarse_step_rad / fine_step_rad: the two
    search steps (the coarse one on pictures half the size); min_texture: grey-level spread
    (std) below which a picture cannot tell (a blank frame); min_overlap: share of the last
    picture that must stay in view; max_cost: normalised alignment error (0 for identical
    pictures, ~2 for unrelated ones) above which the pictures do not show one scene (the
    turn also translated, or something moved); min_contrast: the error at the search's ends
    must exceed the best by this factor (a flat error curve has no minimum to trust);
    sigma_rad: how far off the result is taken to be (one standard deviation)."""

    enabled: bool = True
    search_sigmas: float = 3.0
    coarse_step_rad: float = math.radians(1.0)
    fine_step_rad: float = math.radians(0.25)
    min_texture: float = 1.0
    min_overlap: float = 0.3
    max_cost: float = 0.25
    min_contrast: float = 3.0
    sigma_rad: float = math.radians(0.7)


@dataclass(frozen=True)
class DirectYaw:
    """The turn found (radians, CCW), its alignment error and the share of overlap."""

    dyaw_rad: float
    cost: float
    overlap: float


class _Aligner:
    """Alignment error of one picture pair as a function of the turn, at one resolution."""

    def __init__(
        self, prev_gray: np.ndarray, cur_gray: np.ndarray, K: np.ndarray, pitch_rad: float
    ) -> None:
        self.prev = prev_gray.astype(np.float32)
        self.cur = cur_gray.astype(np.float32)
        self.K = K
        self.Kinv = np.linalg.inv(K)
        self.pitch = pitch_rad
        # a turn about the vertical is the same rotation whatever the heading it starts from
        self.R_world_prev = T_world_cam_from_agent(0.0, 0.0, 0.0, pitch_rad, 0.0)[:3, :3]
        self.ones = np.ones_like(self.cur)

    def cost(self, dyaw_rad: float) -> tuple[float, float]:
        """(error, overlap) with the current picture turned back by dyaw_rad."""
        R_world_cur = T_world_cam_from_agent(0.0, 0.0, dyaw_rad, self.pitch, 0.0)[:3, :3]
        H = self.K @ (R_world_cur.T @ self.R_world_prev) @ self.Kinv  # prev pixel -> cur pixel
        h, w = self.prev.shape
        flags = cv2.WARP_INVERSE_MAP
        warped = cv2.warpPerspective(
            self.cur, H, (w, h), flags=cv2.INTER_LINEAR | flags, borderMode=cv2.BORDER_REPLICATE
        )
        # (the replicated border keeps the interpolation at the picture's edge clean)
        m = (
            cv2.warpPerspective(
                self.ones, H, (w, h), flags=cv2.INTER_NEAREST | flags, borderValue=0.0
            )
            > 0.5
        )
        overlap = float(m.mean())
        if overlap == 0.0:
            return math.inf, 0.0
        a, b = self.prev[m], warped[m]
        a = (a - a.mean()) / (a.std() + 1e-6)
        b = (b - b.mean()) / (b.std() + 1e-6)
        return float(np.mean((a - b) ** 2)), overlap


def turn_yaw(
    prev_gray: np.ndarray,
    cur_gray: np.ndarray,
    K: np.ndarray,
    pitch_rad: float,
    prior_dyaw_rad: float,
    prior_sigma_rad: float,
    config: DirectYawConfig,
) -> DirectYaw | None:
    """The turn between two grey pictures (K their intrinsics, pitch_rad the camera pitch
    both share), searched around the prior; None when the pictures cannot tell
    (too little texture, too little overlap, no clear minimum, or no match)."""
    if prev_gray.std() < config.min_texture or cur_gray.std() < config.min_texture:
        return None
    half = config.search_sigmas * prior_sigma_rad
    # coarse: pictures half the size (K scaled with them, pixel centres kept)
    small = (prev_gray.shape[1] // 2, prev_gray.shape[0] // 2)
    S = np.diag([0.5, 0.5, 1.0])
    S[:2, 2] = -0.25
    coarse = _Aligner(
        cv2.resize(prev_gray, small, interpolation=cv2.INTER_AREA),
        cv2.resize(cur_gray, small, interpolation=cv2.INTER_AREA),
        S @ K,
        pitch_rad,
    )
    n = max(1, math.ceil(half / config.coarse_step_rad))
    grid = prior_dyaw_rad + config.coarse_step_rad * np.arange(-n, n + 1)
    errs = np.array([coarse.cost(float(y))[0] for y in grid])
    k = int(np.argmin(errs))
    if not np.isfinite(errs[k]) or min(errs[0], errs[-1]) < config.min_contrast * errs[k]:
        return None
    if k in (0, len(grid) - 1):
        return None  # the minimum is at the search's edge: beyond what the prior allows
    fine = _Aligner(prev_gray, cur_gray, K, pitch_rad)
    m = max(1, math.ceil(config.coarse_step_rad / config.fine_step_rad))
    fgrid = grid[k] + config.fine_step_rad * np.arange(-m, m + 1)
    fine_out = [fine.cost(float(y)) for y in fgrid]
    ferr = np.array([c for c, _ in fine_out])
    j = int(np.argmin(ferr))
    best, overlap = float(fgrid[j]), fine_out[j][1]
    if 0 < j < len(fgrid) - 1:
        # the parabola through the minimum and its neighbours
        e0, e1, e2 = ferr[j - 1], ferr[j], ferr[j + 1]
        den = e0 - 2 * e1 + e2
        if den > 0:
            best += 0.5 * (e0 - e2) / den * config.fine_step_rad
    if ferr[j] > config.max_cost or overlap < config.min_overlap:
        return None
    return DirectYaw(best, float(ferr[j]), overlap)
