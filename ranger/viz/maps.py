"""PNG renderings of the navigation maps, small enough for a chat client (<= 512 px a side)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ranger.mapping.grids import OccupancyGrids
from ranger.mapping.object_map import MappedObject
from ranger.planning.fmm import Pose2D

MAX_SIDE_PX = 512


def crop_window(grids: OccupancyGrids, margin: int = 20) -> tuple[slice, slice]:
    """Row / column slices of the grid that the map images show (the observed area + margin)."""
    rows, cols = np.nonzero(grids.explored | grids.obstacle)
    if len(rows) == 0:
        h, w = grids.shape
        return slice(h // 2 - 50, h // 2 + 50), slice(w // 2 - 50, w // 2 + 50)
    h, w = grids.shape
    return slice(max(rows.min() - margin, 0), min(rows.max() + margin + 1, h)), slice(
        max(cols.min() - margin, 0), min(cols.max() + margin + 1, w)
    )


def _finish(
    img: np.ndarray,
    grids: OccupancyGrids,
    win: tuple[slice, slice],
    trajectory: Sequence[Pose2D],
    objects: Sequence[MappedObject],
    goal_xy: tuple[float, float] | None,
) -> np.ndarray:
    rs, cs = win

    def px(x: float, y: float) -> tuple[int, int]:
        r, c = grids.to_cell(x, y)
        return c - cs.start, r - rs.start

    for o in objects:
        rows, cols, ok = grids.cells_of(o.points)
        pts = np.stack([cols[ok] - cs.start, rows[ok] - rs.start], 1)
        if len(pts):
            x0, y0 = pts.min(0)
            x1, y1 = pts.max(0)
            cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), (200, 40, 160), 1)
    if len(trajectory) > 1:
        pts = np.array([px(p.x_m, p.y_m) for p in trajectory], np.int32)
        cv2.polylines(img, [pts], False, (30, 90, 220), 1)
    if trajectory:
        p = trajectory[-1]
        c = px(p.x_m, p.y_m)
        tip = (int(c[0] + 8 * np.cos(p.yaw_rad)), int(c[1] + 8 * np.sin(p.yaw_rad)))
        cv2.circle(img, c, 4, (30, 90, 220), -1)
        cv2.line(img, c, tip, (30, 90, 220), 2)
    if goal_xy is not None:
        cv2.drawMarker(img, px(*goal_xy), (220, 30, 30), cv2.MARKER_CROSS, 10, 2)
    img = img[::-1]  # +y up
    scale = MAX_SIDE_PX / max(img.shape[:2])
    scale = min(scale, 4.0)
    return cv2.resize(
        np.ascontiguousarray(img),
        (max(1, int(img.shape[1] * scale)), max(1, int(img.shape[0] * scale))),
        interpolation=cv2.INTER_NEAREST,
    )


def render_nav_map(
    grids: OccupancyGrids,
    trajectory: Sequence[Pose2D] = (),
    objects: Sequence[MappedObject] = (),
    goal_xy: tuple[float, float] | None = None,
) -> np.ndarray:
    """RGB: unexplored grey, seen only by a video light blue-grey, explored free white, obstacles black, frontiers green,
    trajectory blue, objects magenta boxes, goal red cross; +y up, <= 512 px a side."""
    win = crop_window(grids)
    h = win[0].stop - win[0].start
    w = win[1].stop - win[1].start
    img = np.full((h, w, 3), 170, np.uint8)
    img[grids.prior_seen[win]] = (215, 215, 232)
    img[grids.free[win]] = (255, 255, 255)
    img[grids.obstacle[win]] = (30, 30, 30)
    for f in grids.frontiers():
        rr, cc = f.cells[:, 0] - win[0].start, f.cells[:, 1] - win[1].start
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        img[rr[ok], cc[ok]] = (40, 200, 40)
    return _finish(img, grids, win, trajectory, objects, goal_xy)


def render_value_map(
    grids: OccupancyGrids,
    values: np.ndarray,
    trajectory: Sequence[Pose2D] = (),
    objects: Sequence[MappedObject] = (),
    goal_xy: tuple[float, float] | None = None,
) -> np.ndarray:
    """RGB value map (inferno colour map over [min, max] of the observed values, unobserved
    grey, obstacles dark), with the robot, objects and goal drawn on it."""
    win = crop_window(grids)
    v = values[win]
    seen = np.isfinite(v)
    img = np.full((*v.shape, 3), 170, np.uint8)
    if seen.any():
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        norm = np.zeros(v.shape, np.uint8)
        norm[seen] = np.clip((v[seen] - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
        cm = cv2.cvtColor(cv2.applyColorMap(norm, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
        img[seen] = cm[seen]
    img[grids.obstacle[win]] = (20, 20, 20)
    return _finish(img, grids, win, trajectory, objects, goal_xy)


def crop_bounds_m(grids: OccupancyGrids) -> tuple[float, float, float, float]:
    """World extent (x_min, x_max, y_min, y_max) in meters of what the map images show; the
    image's left edge is x_min, its top edge y_max (+y up)."""
    rs, cs = crop_window(grids)
    r = grids.config.resolution_m
    ox, oy = grids.origin_xy
    return ox + cs.start * r, ox + cs.stop * r, oy + rs.start * r, oy + rs.stop * r


def encode_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an RGB image."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def fit_within(width: int, height: int, max_side_px: int) -> tuple[int, int, float]:
    """(width, height, scale) of an image shrunk (never enlarged) to at most max_side_px a side."""
    scale = min(1.0, max_side_px / max(width, height))
    return max(1, int(width * scale)), max(1, int(height * scale)), scale


def encode_jpeg(rgb: np.ndarray, max_side_px: int = 320, quality: int = 80) -> bytes:
    """JPEG bytes of an RGB image downscaled to at most max_side_px a side (see fit_within)."""
    w, h, scale = fit_within(rgb.shape[1], rgb.shape[0], max_side_px)
    if scale < 1.0:
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()
