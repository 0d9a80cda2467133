"""Dense depth of one view by plane sweep against neighbouring views with known poses.

Fronto-parallel planes, uniform in inverse depth, are swept through the reference camera;
each source image is warped onto the reference by the plane's homography and compared with
zero-mean normalised cross-correlation (ZNCC) over a small window. The per-pixel quality is
the best ZNCC times how distinct that minimum is from the rest of the cost curve, so
untextured pixels and pixels whose depth the baseline cannot tell apart (near the epipole,
pure rotation) stay untrusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PlaneSweepConfig:
    """planes: depth hypotheses between min_depth_m and max_depth_m (uniform in 1/depth);
    window_px: ZNCC window side at the sweep resolution; min_texture: grey-level standard
    deviation (0-255) below which a pixel has no depth; separation_planes: how far (in
    planes) the runner-up minimum must lie from the best one (and two sources' minima may
    lie from each other); min_parallax_px: a 10% depth change must move the pixel this far
    in a source for full quality; floor_margin / floor_min_zncc: a pixel is floor when the
    floor plane matches it about as well as the best depth (within floor_margin of the
    cost) and with at least this ZNCC."""

    planes: int = 48
    min_depth_m: float = 0.35
    max_depth_m: float = 8.0
    window_px: int = 7
    min_texture: float = 4.0
    separation_planes: int = 3
    min_parallax_px: float = 0.6
    floor_margin: float = 0.05
    floor_min_zncc: float = 0.75

    def depths(self) -> np.ndarray:
        inv = np.linspace(1.0 / self.min_depth_m, 1.0 / self.max_depth_m, self.planes)
        return (1.0 / inv).astype(np.float64)


@dataclass(frozen=True, eq=False)
class DepthResult:
    """depth_m: (h, w) z-depth in the reference camera (NaN where none); quality: (h, w) in
    [0, 1] (0 = no information); on_floor: (h, w) pixels matched by the floor plane."""

    depth_m: np.ndarray
    quality: np.ndarray
    on_floor: np.ndarray


def _finite_mean(x: np.ndarray, empty: float) -> np.ndarray:
    """Mean over the first axis of the finite entries; `empty` where there are none."""
    if len(x) == 1:
        return np.where(np.isfinite(x[0]), x[0], empty).astype(np.float32)
    if len(x) == 2:
        # the common case (two sweep sources), in fewer passes than the general one
        a, b = x[0], x[1]
        fa, fb = np.isfinite(a), np.isfinite(b)
        both = ((a + b).astype(np.float64) / 2).astype(np.float32)
        return np.where(fa & fb, both, np.where(fa, a, np.where(fb, b, empty))).astype(np.float32)
    fin = np.isfinite(x)
    n = fin.sum(axis=0)
    total = np.where(fin, x, 0.0).sum(axis=0)
    return np.where(n > 0, total / np.maximum(n, 1), empty).astype(np.float32)


def _box(img: np.ndarray, k: int) -> np.ndarray:
    return cv2.boxFilter(img, cv2.CV_32F, (k, k), borderType=cv2.BORDER_REFLECT)


def _plane_cost(
    ref: np.ndarray,
    mu_i: np.ndarray,
    var_i: np.ndarray,
    img: np.ndarray,
    H: np.ndarray,
    pix: np.ndarray,
    k: int,
) -> np.ndarray:
    """1 - ZNCC of ref against img warped by the homography H (ref pixel -> img pixel);
    NaN where the window leaves img."""
    h, w = ref.shape
    warped = cv2.warpPerspective(
        img,
        H,
        (w, h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    # box filters run on sums, so a NaN border would spread along the rows: mark pixels
    # whose window leaves the source image instead
    q = H @ pix
    z = np.where(np.abs(q[2]) > 1e-9, q[2], 1e-9)
    us, vs = q[0] / z, q[1] / z
    m = k // 2
    inside = ((q[2] > 0) & (us >= m) & (us <= w - 1 - m) & (vs >= m) & (vs <= h - 1 - m)).reshape(
        h, w
    )
    mu_j = _box(warped, k)
    var_j = _box(warped * warped, k) - mu_j * mu_j
    cov = _box(ref * warped, k) - mu_i * mu_j
    cost = (1.0 - cov / np.sqrt(np.maximum(var_i * var_j, 1e-6))).astype(np.float32, copy=False)
    cost[~inside] = np.nan
    return cost


def plane_sweep(
    ref: np.ndarray,
    K: np.ndarray,
    sources: list[tuple[np.ndarray, np.ndarray]],
    config: PlaneSweepConfig,
    floor: tuple[np.ndarray, float] | None = None,
) -> DepthResult:
    """Depth of the reference image.

    floor: the floor plane in the reference camera, (unit normal n, distance d) with
    n . X = d for floor points X. The floor is slanted against the fronto-parallel planes,
    which smear it; tested as a plane of its own it is found wherever it has texture, and
    those pixels get the floor's exact depth.

    Args:
        ref: (h, w) float32 grey image of the reference view.
        K: (3, 3) intrinsics at this resolution.
        sources: (image, T_src_ref) pairs: (h, w) float32 grey images of other views and the
            4x4 transform taking reference-camera points to that view's camera (meters).
    """
    h, w = ref.shape
    k = config.window_px
    depths = config.depths()
    P = len(depths)
    mu_i = _box(ref, k)
    var_i = np.maximum(_box(ref * ref, k) - mu_i * mu_i, 0.0)
    Kinv = np.linalg.inv(K)
    n = np.array([0.0, 0.0, 1.0])
    pix = np.stack(
        [
            np.tile(np.arange(w, dtype=np.float64), h),
            np.repeat(np.arange(h, dtype=np.float64), w),
            np.ones(h * w),
        ]
    )
    S = len(sources)
    per = np.full((S, P, h, w), np.nan, dtype=np.float32)
    homs = []
    for si, (img, T) in enumerate(sources):
        R, t = T[:3, :3], T[:3, 3]
        homs.append((R, t))
        for p, d in enumerate(depths):
            H = K @ (R + np.outer(t, n) / d) @ Kinv
            per[si, p] = _plane_cost(ref, mu_i, var_i, img, H, pix, k)
    cost = _finite_mean(per, np.nan)
    valid = np.isfinite(cost).mean(axis=0) >= 0.6
    c = np.where(np.isfinite(cost), cost, 2.0)
    best = c.argmin(axis=0)
    rows, cols = np.indices((h, w))
    c1 = c[best, rows, cols]
    # runner-up: the best cost at least separation_planes away from the winner (the planes
    # nearer than that are masked; a clipped index lies nearer still)
    near = c.copy()
    for o in range(1 - config.separation_planes, config.separation_planes):
        near[np.clip(best + o, 0, P - 1), rows, cols] = 2.0
    c2 = near.min(axis=0)
    # sub-plane refinement by a parabola through the neighbours, in inverse depth
    inv = 1.0 / depths
    b0 = np.clip(best - 1, 0, P - 1)
    b2 = np.clip(best + 1, 0, P - 1)
    cm, cp = c[b0, rows, cols], c[b2, rows, cols]
    den = cm - 2 * c1 + cp
    off = np.where(den > 1e-6, 0.5 * (cm - cp) / np.maximum(den, 1e-6), 0.0)
    off = np.clip(off, -0.5, 0.5)
    step = inv[1] - inv[0] if P > 1 else 0.0
    inv_best = inv[best] + off * step
    depth = (1.0 / np.maximum(inv_best, 1e-6)).astype(np.float32)
    zncc_best = np.clip(1.0 - c1, 0.0, 1.0)
    distinct = np.clip((c2 - c1) / 0.3, 0.0, 1.0)
    quality = (zncc_best * distinct).astype(np.float32)
    # how far a 10% depth change moves the pixel in the best source: below a pixel the
    # baseline cannot tell depths apart (near the epipole, far away, short baselines)
    rays_flat = (Kinv @ pix).T
    rays = rays_flat.reshape(h, w, 3)
    sens = np.zeros((h, w))
    for R, t in homs:
        a = rays * depth[..., None].astype(np.float64)
        pa, pb = a @ R.T + t, 1.1 * a @ R.T + t
        za, zb = np.maximum(pa[..., 2], 1e-3), np.maximum(pb[..., 2], 1e-3)
        du = K[0, 0] * (pa[..., 0] / za - pb[..., 0] / zb)
        dv = K[1, 1] * (pa[..., 1] / za - pb[..., 1] / zb)
        sens = np.maximum(sens, np.nan_to_num(np.hypot(du, dv)))
    quality *= np.clip(sens / config.min_parallax_px, 0.0, 1.0).astype(np.float32)
    if S > 1:
        # the sources must agree on the depth where each of them sees the pixel
        fin = np.isfinite(per)
        arg = np.where(fin, per, 2.0).argmin(axis=1)
        seen = fin.mean(axis=1) >= 0.6
        both = seen.all(axis=0)
        spread = arg.max(axis=0) - arg.min(axis=0)
        quality[both & (spread > config.separation_planes)] *= 0.3
    texture = np.sqrt(var_i) >= config.min_texture
    interior = (best > 0) & (best < P - 1)
    ok = valid & texture & interior & np.isfinite(cost[best, rows, cols])
    is_floor = np.zeros((h, w), bool)
    if floor is not None:
        nf, df = floor
        ray_n = rays_flat @ nf  # n . (z-normalised ray)
        fl = np.stack(
            [
                _plane_cost(ref, mu_i, var_i, img, K @ (R + np.outer(t, nf) / df) @ Kinv, pix, k)
                for (img, _), (R, t) in zip(sources, homs, strict=True)
            ]
        )
        c_floor = _finite_mean(fl, 2.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            d_floor = np.where(ray_n > 1e-3, df / ray_n, np.inf).reshape(h, w)
        is_floor = (
            texture
            & np.isfinite(d_floor)
            & (d_floor < config.max_depth_m)
            & (c_floor <= c1 + config.floor_margin)
            & (c_floor <= 1.0 - config.floor_min_zncc)
        )
        depth[is_floor] = d_floor[is_floor]
        quality[is_floor] = np.maximum(quality[is_floor], 1.0 - c_floor[is_floor])
        ok |= is_floor
    quality[~ok] = 0.0
    depth[~ok] = np.nan
    return DepthResult(depth, quality, is_floor & ok)
