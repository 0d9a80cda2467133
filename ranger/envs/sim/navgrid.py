"""Ground-truth free space, geodesic distances (Fast Marching) and goal view points.

These are privileged: evaluation and the privileged baseline use them, the RGB-only stack
never does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d
import skfmm

from ranger.envs.sim.raycast import cast_rays, first_instance, make_raycasting_scene
from ranger.envs.sim.scene import Scene, SceneObject

OBSTACLE_BAND_M = (0.05, 1.5)
SURFACE_SAMPLE_SPACING_M = 0.02


@dataclass(frozen=True, eq=False)
class NavGrid:
    """Top-down grid: rows along +y, columns along +x, cell (0, 0) with its corner at origin_xy.

    Attributes:
        origin_xy: world (x, y) in meters of the corner of cell (0, 0).
        resolution_m: cell size.
        floor: cells with floor under them.
        occupied: cells with geometry in the obstacle height band (not inflated).
        navigable: cells where the agent's centre may be (floor, inflated by the body
            radius plus half a cell, in the largest connected component).
    """

    origin_xy: tuple[float, float]
    resolution_m: float
    floor: np.ndarray
    occupied: np.ndarray
    navigable: np.ndarray
    clearance_m: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.navigable.shape
        return int(h), int(w)

    def to_cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of the cell containing a world point (may be outside the grid)."""
        return (
            int(math.floor((y_m - self.origin_xy[1]) / self.resolution_m)),
            int(math.floor((x_m - self.origin_xy[0]) / self.resolution_m)),
        )

    def to_world(
        self, row: int | np.ndarray, col: int | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of cell centres."""
        return (
            self.origin_xy[0] + (np.asarray(col) + 0.5) * self.resolution_m,
            self.origin_xy[1] + (np.asarray(row) + 0.5) * self.resolution_m,
        )

    def in_bounds(self, row: int, col: int) -> bool:
        h, w = self.shape
        return 0 <= row < h and 0 <= col < w

    def is_navigable(self, x_m: float, y_m: float) -> bool:
        r, c = self.to_cell(x_m, y_m)
        return self.in_bounds(r, c) and bool(self.navigable[r, c])

    def geodesic_field(self, targets: np.ndarray) -> np.ndarray:
        """Geodesic distance (meters) from every cell to the nearest target cell, by FMM over
        navigable cells; inf where unreachable. targets: boolean mask of the grid's shape."""
        tgt = targets & self.navigable
        field = np.full(self.shape, np.inf)
        if not tgt.any():
            return field
        _, labels = cv2.connectedComponents(self.navigable.astype(np.uint8), connectivity=4)
        reach = np.isin(labels, np.unique(labels[tgt]))
        phi = np.where(tgt, -1.0, 1.0)
        d = skfmm.distance(np.ma.MaskedArray(phi, mask=~reach), dx=self.resolution_m)
        # the zero level set lies half a cell outside the targets: shift to centre-to-centre
        vals = np.ma.filled(d, np.inf) + self.resolution_m / 2
        field[reach] = vals[reach]
        field[tgt] = 0.0
        return field

    def field_at(self, field: np.ndarray, x_m: float, y_m: float) -> float:
        """Value of a distance field at a world point: its cell's value, or off the navigable
        cells, the nearest finite cell within 2 cells plus the distance to it (else inf)."""
        r, c = self.to_cell(x_m, y_m)
        if self.in_bounds(r, c) and math.isfinite(field[r, c]):
            return float(field[r, c])
        best = math.inf
        for dr in range(-2, 3):
            for dc in range(-2, 3):
                rr, cc = r + dr, c + dc
                if self.in_bounds(rr, cc) and math.isfinite(field[rr, cc]):
                    cx, cy = self.to_world(rr, cc)
                    best = min(
                        best, float(field[rr, cc]) + math.hypot(float(cx) - x_m, float(cy) - y_m)
                    )
        return best


def _sample_surface(scene: Scene, spacing_m: float) -> np.ndarray:
    """Points on every face, about one per spacing^2, plus vertices and edge midpoints."""
    v = scene.vertices[scene.triangles]
    a, b, c = v[:, 0], v[:, 1], v[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    counts = np.ceil(area / spacing_m**2).astype(np.int64)
    rng = np.random.default_rng(0)
    idx = np.repeat(np.arange(len(area)), counts)
    r1, r2 = rng.random(len(idx)), rng.random(len(idx))
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[idx] + (s * (1 - r2))[:, None] * b[idx] + (s * r2)[:, None] * c[idx]
    return np.vstack([pts, a, b, c, (a + b) / 2, (b + c) / 2, (a + c) / 2])


def build_navgrid(scene: Scene, radius_m: float, resolution_m: float = 0.05) -> NavGrid:
    """Rasterise obstacles in the height band, find floor by downward rays, inflate by radius."""
    lo, hi = scene.bounds
    origin = (float(lo[0]) - 0.25, float(lo[1]) - 0.25)
    w = int(math.ceil((hi[0] - origin[0] + 0.25) / resolution_m))
    h = int(math.ceil((hi[1] - origin[1] + 0.25) / resolution_m))
    pts = _sample_surface(scene, SURFACE_SAMPLE_SPACING_M)
    band = (pts[:, 2] > OBSTACLE_BAND_M[0]) & (pts[:, 2] < OBSTACLE_BAND_M[1])
    pts = pts[band]
    cols = np.floor((pts[:, 0] - origin[0]) / resolution_m).astype(np.int64)
    rows = np.floor((pts[:, 1] - origin[1]) / resolution_m).astype(np.int64)
    ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    occupied = np.zeros((h, w), dtype=bool)
    occupied[rows[ok], cols[ok]] = True

    rc = make_raycasting_scene(scene.vertices, scene.triangles)
    rr, cc = np.mgrid[0:h, 0:w]
    xs = origin[0] + (cc.ravel() + 0.5) * resolution_m
    ys = origin[1] + (rr.ravel() + 0.5) * resolution_m
    z0 = OBSTACLE_BAND_M[0] - 0.01
    rays = np.stack(
        [xs, ys, np.full_like(xs, z0), np.zeros_like(xs), np.zeros_like(xs), -np.ones_like(xs)], 1
    )
    t = cast_rays(rc, rays)["t_hit"]
    floor = (np.abs(t - z0) < 0.03).reshape(h, w)

    # clearance: distance from each cell centre to the nearest occupied or floorless cell centre
    blocked = occupied | ~floor
    clearance = (
        cv2.distanceTransform((~blocked).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        * resolution_m
    )
    free = floor & (clearance > radius_m + resolution_m / 2)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=4)
    if n > 1:
        biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        free = labels == biggest
    return NavGrid(origin, resolution_m, floor, occupied, free, clearance.astype(np.float32))


def view_points(
    scene: Scene,
    grid: NavGrid,
    obj: SceneObject,
    rc: o3d.t.geometry.RaycastingScene,
    camera_height_m: float,
    max_distance_m: float = 1.0,
    samples: int = 12,
) -> np.ndarray:
    """Navigable cells within max_distance_m of the object's footprint from which a ray at camera
    height reaches the object first (Habitat's goal view points). Returns a boolean mask."""
    x0, y0 = obj.bbox_min[0] - max_distance_m, obj.bbox_min[1] - max_distance_m
    x1, y1 = obj.bbox_max[0] + max_distance_m, obj.bbox_max[1] + max_distance_m
    r0, c0 = grid.to_cell(x0, y0)
    r1, c1 = grid.to_cell(x1, y1)
    h, w = grid.shape
    r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1 + 1, h), min(c1 + 1, w)
    mask = np.zeros(grid.shape, dtype=bool)
    if r0 >= r1 or c0 >= c1:
        return mask
    sub = grid.navigable[r0:r1, c0:c1]
    rows, cols = np.nonzero(sub)
    rows, cols = rows + r0, cols + c0
    xs, ys = grid.to_world(rows, cols)
    dx = np.maximum(np.maximum(obj.bbox_min[0] - xs, 0), xs - obj.bbox_max[0])
    dy = np.maximum(np.maximum(obj.bbox_min[1] - ys, 0), ys - obj.bbox_max[1])
    near = np.hypot(dx, dy) <= max_distance_m
    rows, cols, xs, ys = rows[near], cols[near], xs[near], ys[near]
    if len(rows) == 0:
        return mask
    # target points: the object's own vertices (a deterministic subset) and its box centre
    fids = np.concatenate([np.arange(a, b) for a, b in obj.face_ranges])
    verts = scene.vertices[np.unique(scene.triangles[fids].ravel())]
    step = max(1, len(verts) // samples)
    centre = np.asarray(obj.center)
    targets = np.vstack([centre, centre + (verts[::step][:samples] - centre) * 0.9])
    origins = np.stack([xs, ys, np.full_like(xs, camera_height_m)], 1)
    o = np.repeat(origins, len(targets), axis=0)
    d = np.tile(targets, (len(origins), 1)) - o
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    rays = np.hstack([o, d / np.maximum(dist, 1e-9)]).astype(np.float32)
    inst = first_instance(rc, rays, scene.face_instance)
    seen = (inst == obj.id).reshape(len(origins), len(targets)).any(axis=1)
    mask[rows[seen], cols[seen]] = True
    return mask
