"""Top-down map image of a scene: rooms, walls, free space, objects with labels."""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType

import cv2
import numpy as np

from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES, RoomType
from ranger.envs.sim.navgrid import NavGrid
from ranger.envs.sim.scene import Scene

_ROOM_COLORS = MappingProxyType(
    {
        RoomType.BEDROOM: (206, 214, 240),
        RoomType.BATHROOM: (200, 236, 240),
        RoomType.KITCHEN: (244, 226, 196),
        RoomType.LIVING_ROOM: (212, 238, 206),
        RoomType.DINING_ROOM: (240, 214, 214),
        RoomType.OFFICE: (226, 216, 240),
        RoomType.HALLWAY: (226, 226, 226),
    }
)
_GOAL_COLOR = (200, 40, 40)
_OTHER_COLOR = (110, 110, 110)
_SKIP = frozenset({"wall", "floor", "ceiling", "picture", "window", "door"})


def render_topdown(
    scene: Scene,
    grid: NavGrid,
    px_per_m: float = 40.0,
    trajectory_xy: Sequence[tuple[float, float]] = (),
    labels: bool = True,
) -> np.ndarray:
    """RGB image (uint8) with +y up; rooms tinted by type, navigable space lighter,
    ObjectNav categories in red, other furniture grey."""
    lo, hi = scene.bounds
    x0, y0 = float(lo[0]) - 0.3, float(lo[1]) - 0.3
    w = int((hi[0] - x0 + 0.3) * px_per_m)
    h = int((hi[1] - y0 + 0.3) * px_per_m)
    img = np.full((h, w, 3), 255, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return int((x - x0) * px_per_m), int(h - 1 - (y - y0) * px_per_m)

    for r in scene.rooms:
        cv2.rectangle(
            img,
            px(r.x_min, r.y_min),
            px(r.x_max, r.y_max),
            _ROOM_COLORS.get(r.type, (230, 230, 230)),
            -1,
        )
    # navigable cells brightened, occupied cells dark
    ys, xs = np.mgrid[0:h, 0:w]
    wx = x0 + (xs + 0.5) / px_per_m
    wy = y0 + (h - 1 - ys + 0.5) / px_per_m
    rr = np.floor((wy - grid.origin_xy[1]) / grid.resolution_m).astype(int)
    cc = np.floor((wx - grid.origin_xy[0]) / grid.resolution_m).astype(int)
    ok = (rr >= 0) & (rr < grid.shape[0]) & (cc >= 0) & (cc < grid.shape[1])
    nav = np.zeros((h, w), bool)
    occ = np.zeros((h, w), bool)
    nav[ok] = grid.navigable[rr[ok], cc[ok]]
    occ[ok] = grid.occupied[rr[ok], cc[ok]]
    img[nav] = (0.55 * img[nav] + 0.45 * 255).astype(np.uint8)
    img[occ] = (60, 60, 60)
    for o in scene.objects:
        if o.category in _SKIP:
            continue
        color = _GOAL_COLOR if o.category in OBJECTNAV_CATEGORIES else _OTHER_COLOR
        cv2.rectangle(
            img, px(o.bbox_min[0], o.bbox_min[1]), px(o.bbox_max[0], o.bbox_max[1]), color, 2
        )
    if len(trajectory_xy) > 1:
        pts = np.array([px(x, y) for x, y in trajectory_xy], np.int32)
        cv2.polylines(img, [pts], False, (30, 90, 220), 2)
    if labels:
        for r in scene.rooms:
            cx, cy = px(r.x_min + 0.1, r.y_max - 0.1)
            cv2.putText(
                img,
                r.type.value.replace("_", " "),
                (cx, cy + 14),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (40, 40, 40),
                1,
                cv2.LINE_AA,
            )
        for o in scene.objects:
            if o.category in OBJECTNAV_CATEGORIES:
                cx, cy = px(o.center[0], o.center[1])
                cv2.putText(
                    img,
                    o.category,
                    (cx - 20, cy + 4),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.4,
                    _GOAL_COLOR,
                    1,
                    cv2.LINE_AA,
                )
    return img
