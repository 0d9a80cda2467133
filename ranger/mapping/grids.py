"""Obstacle, explored and frontier maps from metric point maps.

Grid convention (same as the simulator's): rows along +y, columns along +x, cell (0, 0)
with its corner at `origin_xy`. Heights are relative to the floor the geometry reports.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ranger.geometry.base import CONFIDENCE_THRESHOLD, GeometryEstimate
from ranger.mapping.floor_scan import FloorScan

#: a min_hits no cell reaches: with_min_hits(DEPTH_IGNORED) plans without depth obstacles
DEPTH_IGNORED = 2**31 - 1


@dataclass(frozen=True)
class GridConfig:
    """resolution_m: cell size; size_m: side of the square map centred on the start;
    obstacle_band_m: heights above the floor that block the robot; floor_tolerance_m:
    points this close to the floor are floor; min_hits: points needed to call a cell an
    obstacle; max_range_m: farther points are ignored; frontier_min_cells: smaller
    frontier clusters are dropped; floor_min_hits: floor scans (mapping/floor_scan.py) that
    must end in a cell, and at least half as many as passed through it, to make it an
    obstacle; stood_margin_m: no cell within the body radius less this margin of where the
    robot has stood is an obstacle (the margin allows for the pose error), None to keep
    them; floor_veto: depth points make a cell an obstacle only where they number at least
    this many per floor scan that passed through it (None: floor scans never veto).
    Monocular depth puts stray points on open floor (a wall's depth underestimated, a floor
    patch matched wrong): over one episode (scene 4 ep 0, true pose) those cells had a
    median 5 points against 42 scans that saw floor there, the real obstacles' 9 points
    against 4 scans; 0.5 dropped 96% of the stray cells and 29% of the real ones, which
    the floor scan's feet and the bumps still map. detected_depth_votes: depth points
    that fell inside a detection's mask (add_detected) are not outvoted: the floor a scan
    sees under a chair's seat or a table's top is free, the seat or the top is not. In
    four held-out `rgb` episodes this kept 38-128 more cells per episode, 61% of them
    within 0.1 m of a real obstacle (chairs and tables the most); the tables stay thin
    (one episode's explored table cells: 5% obstacle without, 7% with)."""

    resolution_m: float = 0.05
    size_m: float = 40.0
    obstacle_band_m: tuple[float, float] = (0.08, 1.5)
    floor_tolerance_m: float = 0.05
    min_hits: int = 2
    max_range_m: float = 5.0
    frontier_min_cells: int = 6
    floor_min_hits: int = 2
    stood_margin_m: float | None = None
    floor_veto: float | None = None
    detected_depth_votes: bool = False


@dataclass(frozen=True, eq=False)
class Frontier:
    """A frontier cluster: its cells (row, col), size and the target cell nearest its centroid
    (target_xy: that cell's centre, world x, y in meters)."""

    cells: np.ndarray
    target_cell: tuple[int, int]
    target_xy: tuple[float, float]

    @property
    def size(self) -> int:
        return len(self.cells)


class OccupancyGrids:
    """Obstacle hit counts, explored cells and robot-footprint free space."""

    def __init__(self, config: GridConfig, center_xy: tuple[float, float]) -> None:
        self.config = config
        n = int(math.ceil(config.size_m / config.resolution_m))
        self.shape = (n, n)
        half = n * config.resolution_m / 2
        self.origin_xy = (center_xy[0] - half, center_xy[1] - half)
        self.obstacle_hits = np.zeros(self.shape, dtype=np.int32)
        # those of the depth points that fell inside a detection's mask (add_detected)
        self.detected_hits = np.zeros(self.shape, dtype=np.int32)
        # floor scans: how often one ended in a cell (an obstacle's foot) or passed through it
        self.floor_hits = np.zeros(self.shape, dtype=np.int32)
        self.floor_passes = np.zeros(self.shape, dtype=np.int32)
        self.explored = np.zeros(self.shape, dtype=bool)
        self.known_free = np.zeros(self.shape, dtype=bool)
        self.blocked = np.zeros(self.shape, dtype=bool)  # from collisions
        self.visited = np.zeros(self.shape, dtype=bool)  # cells the robot's centre has been on
        self.stood = np.zeros(self.shape, dtype=bool)  # cells under the body where it stood
        # cells a prior map (a contextual video) observed: frontiers look past them first
        self.prior_seen = np.zeros(self.shape, dtype=bool)
        # obstacle hits a prior map gave: what the robot itself sees as free floor overrides
        # them (furniture moved since the video, depth noise in a monocular video map)
        self.prior_hits = np.zeros(self.shape, dtype=np.int32)
        self._seen_free: tuple[int, np.ndarray] | None = None
        self._floor_obstacle: tuple[int, np.ndarray] | None = None
        self.has_prior = False
        self._last_cell: tuple[int, int] | None = None
        self.version = 0  # bumped on every change; caches key on it
        self._lo = [n, n]  # bounding box (rows, cols) of everything observed so far
        self._hi = [-1, -1]
        self._clearance: tuple[int, np.ndarray] | None = None
        self._near_marks: tuple[int, float, np.ndarray] | None = None

    def with_min_hits(self, min_hits: int) -> OccupancyGrids:
        """A read-only view of this map (the same arrays, as they are now) in which a cell
        takes min_hits depth points to be an obstacle; floor-scan obstacles and collision
        marks stay. For planning once more when monocular depth noise, inflated by the
        body radius, has closed every way out. Make a fresh view after the map changes."""
        view = copy.copy(self)
        view.config = replace(self.config, min_hits=min_hits)
        view._seen_free = view._floor_obstacle = view._clearance = None
        return view

    def _grow(self, r0: int, c0: int, r1: int, c1: int) -> None:
        self._lo = [min(self._lo[0], r0), min(self._lo[1], c0)]
        self._hi = [max(self._hi[0], r1), max(self._hi[1], c1)]
        self.version += 1

    def _grow_cells(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """Grow the observed box to cover these cells (none: no change)."""
        if len(rows):
            self._grow(int(rows.min()), int(cols.min()), int(rows.max()), int(cols.max()))

    def note_extent(self, r0: int, c0: int, r1: int, c1: int) -> None:
        """Cells (rows r0..r1, columns c0..c1) were written from outside (a merged map)."""
        self._grow(r0, c0, r1, c1)

    def window(self, margin_m: float = 1.5) -> tuple[slice, slice]:
        """Row / column slices around everything observed, plus a margin."""
        m = int(round(margin_m / self.config.resolution_m))
        h, w = self.shape
        if self._hi[0] < 0:
            return slice(h // 2 - m, h // 2 + m), slice(w // 2 - m, w // 2 + m)
        return (
            slice(max(self._lo[0] - m, 0), min(self._hi[0] + m + 1, h)),
            slice(max(self._lo[1] - m, 0), min(self._hi[1] + m + 1, w)),
        )

    # -- coordinates ---------------------------------------------------------------------
    def to_cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        r = self.config.resolution_m
        return int(math.floor((y_m - self.origin_xy[1]) / r)), int(
            math.floor((x_m - self.origin_xy[0]) / r)
        )

    def to_world(self, row: float, col: float) -> tuple[float, float]:
        r = self.config.resolution_m
        return self.origin_xy[0] + (col + 0.5) * r, self.origin_xy[1] + (row + 0.5) * r

    def cells_to_world(self, cells: np.ndarray) -> np.ndarray:
        """(N, 2) world (x, y) of cell centres given (N, 2) (row, col)."""
        r = self.config.resolution_m
        return np.stack(
            [
                self.origin_xy[0] + (cells[:, 1] + 0.5) * r,
                self.origin_xy[1] + (cells[:, 0] + 0.5) * r,
            ],
            1,
        )

    def cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows, cols of world points (N, >=2) and a mask of those inside the grid."""
        r = self.config.resolution_m
        cols = np.floor((xy[:, 0] - self.origin_xy[0]) / r).astype(np.int64)
        rows = np.floor((xy[:, 1] - self.origin_xy[1]) / r).astype(np.int64)
        ok = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        return rows, cols, ok

    # -- maps ----------------------------------------------------------------------------
    @property
    def obstacle(self) -> np.ndarray:
        """Cells hit min_hits times by the robot's own points, marked by a collision, where
        floor scans ended often enough (see floor_obstacle), or hit min_hits times in a prior
        map and not seen free by the robot."""
        k = self.config.min_hits
        depth = self.obstacle_hits >= k
        if self.config.floor_veto is not None:
            # only the few cells with enough points need the vote (read several times a step)
            i = np.flatnonzero(depth)
            depth.flat[i] = ~self._outvoted(i, self.config.floor_veto)
        own = depth | self.floor_obstacle
        if self.config.stood_margin_m is not None:
            own &= ~self.stood
        # a bump is the body's own evidence, not depth: where the robot once believed it
        # stood (a pose that predicted a move the bump stopped), it still blocks
        own |= self.blocked
        if not self.has_prior:
            return own
        if self._seen_free is None or self._seen_free[0] != self.version:
            # free well inside the robot's own fans: their edges touch the obstacles that
            # ended them, which must not clear the video's hits on the same obstacle
            inner = cv2.erode(self.known_free.astype(np.uint8), np.ones((5, 5), np.uint8))
            self._seen_free = (self.version, inner.astype(bool))
        return own | ((self.prior_hits >= k) & ~self._seen_free[1])

    def drop_prior_obstacles(self) -> bool:
        """Forget the prior maps' obstacle hits (what they saw stays, for the frontiers);
        False when there were none."""
        if not self.prior_hits.any():
            return False
        self.prior_hits[:] = 0
        self.version += 1
        return True

    def voted_hits(self) -> np.ndarray:
        """obstacle_hits with the cells that the floor scans outvote (see floor_veto) set
        to 0: the depth evidence that this map itself counts (a copy)."""
        hits = self.obstacle_hits.copy()
        if self.config.floor_veto is not None:
            i = np.flatnonzero(hits)
            hits.flat[i[self._outvoted(i, self.config.floor_veto)]] = 0
        return hits

    def _outvoted(self, flat_cells: np.ndarray, veto: float) -> np.ndarray:
        """Which of the cells (flat indices) have fewer depth points than veto times the
        floor scans that passed through them (and, with detected_depth_votes, fewer than
        min_hits of them inside detections)."""
        out = self.obstacle_hits.flat[flat_cells] < veto * self.floor_passes.flat[flat_cells]
        if self.config.detected_depth_votes:
            out &= self.detected_hits.flat[flat_cells] < self.config.min_hits
        return out

    @property
    def floor_obstacle(self) -> np.ndarray:
        """Cells where floor scans ended at least floor_min_hits times and at least half as
        often as scans passed through them (a boundary error that one frame made is
        outvoted by the frames that saw floor there)."""
        # read several times per step (obstacle, free, clearance, frontiers): once per change
        if self._floor_obstacle is None or self._floor_obstacle[0] != self.version:
            h = self.floor_hits
            ob = (h >= self.config.floor_min_hits) & (2 * h >= self.floor_passes)
            self._floor_obstacle = (self.version, ob)
        return self._floor_obstacle[1]

    @property
    def free(self) -> np.ndarray:
        return (self.explored | self.known_free) & ~self.obstacle

    def clearance_m(self) -> np.ndarray:
        """Distance (meters) from each cell centre to the nearest obstacle cell centre
        (computed around the observed area, large elsewhere; cached until the map changes)."""
        if self._clearance is not None and self._clearance[0] == self.version:
            return self._clearance[1]
        win = self.window(2.0)
        out = np.full(self.shape, 99.0, dtype=np.float32)
        free = (~self.obstacle[win]).astype(np.uint8)
        out[win] = (
            cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
            * self.config.resolution_m
        )
        self._clearance = (self.version, out)
        return out

    def sight_blocked(
        self,
        from_xy: np.ndarray,
        to_xy: np.ndarray,
        obstacle: np.ndarray | None = None,
        skip_start_m: float = 0.25,
        skip_end_m: float = 0.15,
    ) -> bool:
        """Whether an obstacle cell (of obstacle, default self.obstacle) lies on the segment
        between two points (x, y in meters), leaving out its first skip_start_m (the robot's
        own footprint) and its last skip_end_m (what is looked at maps as obstacle itself)."""
        ob = self.obstacle if obstacle is None else obstacle
        a, b = np.asarray(from_xy, dtype=float), np.asarray(to_xy, dtype=float)
        length = float(np.linalg.norm(b - a))
        if length <= skip_start_m + skip_end_m:
            return False
        step = self.config.resolution_m / 2
        t = np.arange(skip_start_m, length - skip_end_m, step) / length
        rows, cols, inside = self.cells_of(a[None] + t[:, None] * (b - a)[None])
        return bool(ob[rows[inside], cols[inside]].any())

    def near_marks(self, radius_m: float) -> np.ndarray:
        """Cells within radius_m of a collision mark (cached until the map changes)."""
        c = self._near_marks
        if c is not None and c[0] == self.version and c[1] == radius_m:
            return c[2]
        if not self.blocked.any():
            out = np.zeros(self.shape, dtype=bool)
        else:
            k = max(1, round(radius_m / self.config.resolution_m))
            disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
            out = cv2.dilate(self.blocked.astype(np.uint8), disk) > 0
        self._near_marks = (self.version, radius_m, out)
        return out

    # -- updates -------------------------------------------------------------------------
    def integrate(self, geo: GeometryEstimate) -> None:
        """Add a frame's confident points: band points are obstacle hits, every point is
        explored, and the floor seen in each image column up to the first obstacle is free."""
        pm = geo.point_map
        if pm is None:
            return
        c = self.config
        T = geo.T_world_cam
        ok = pm.confidence >= CONFIDENCE_THRESHOLD
        pc = pm.points_cam
        rng_m = np.linalg.norm(pc, axis=-1)
        ok &= rng_m <= c.max_range_m
        pw = pc @ T[:3, :3].T + T[:3, 3]
        height = pw[..., 2] - geo.floor_z_m
        in_band = ok & (height > c.obstacle_band_m[0]) & (height < c.obstacle_band_m[1])
        is_floor = ok & (np.abs(height) <= c.floor_tolerance_m)
        rows, cols, inside = self.cells_of(pw[in_band])
        np.add.at(self.obstacle_hits, (rows[inside], cols[inside]), 1)
        # ceiling points say nothing about the floor under them
        seen = ok & (height < c.obstacle_band_m[1])
        rows, cols, inside = self.cells_of(pw[seen])
        self.explored[rows[inside], cols[inside]] = True
        self._grow_cells(rows[inside], cols[inside])
        self._integrate_fan(T[:3, 3], pw, in_band, is_floor)

    def _integrate_fan(
        self, cam: np.ndarray, pw: np.ndarray, in_band: np.ndarray, is_floor: np.ndarray
    ) -> None:
        """Free space as a 2D "laser scan": per image column, the floor up to the nearest
        obstacle (or up to the obstacle itself when no floor shows in that column). Only
        adjacent columns that both saw something are joined (one triangle each), so space
        hidden between columns (beyond a door jamb, behind a sofa) stays unknown."""
        d2 = np.hypot(pw[..., 0] - cam[0], pw[..., 1] - cam[1])
        cols = np.arange(d2.shape[1])
        band_d = np.where(in_band, d2, np.inf)
        obst_idx = band_d.argmin(axis=0)
        obst_d = band_d[obst_idx, cols]
        floor_d = np.where(is_floor & (d2 < obst_d[None, :]), d2, -1.0)
        reach_idx = floor_d.argmax(axis=0)
        valid = floor_d[reach_idx, cols] > 0
        end = pw[reach_idx, cols, :2]
        # a column that sees an obstacle but no floor (a wall close by, the floor in front of
        # it below the image): its ray crossed the obstacle band unblocked up to the obstacle
        wall_only = ~valid & np.isfinite(obst_d)
        end[wall_only] = pw[obst_idx[wall_only], cols[wall_only], :2]
        valid |= wall_only
        fan = self._fill_fan(cam[:2], end, valid)
        if fan is not None:
            self._add_free(*fan)

    def _fill_fan(
        self, cam_xy: np.ndarray, end: np.ndarray, valid: np.ndarray
    ) -> tuple[np.ndarray, int, int] | None:
        """The triangles from the camera to each pair of adjacent valid ray ends, as a mask
        over rows r0.. and columns c0.. of the grid (None when there are none)."""
        pairs = np.flatnonzero(valid[:-1] & valid[1:])
        if len(pairs) == 0:
            return None
        r = self.config.resolution_m
        # fillPoly pixel centres sit on integers; cell (i, j) has its centre at (j + 0.5) r
        cam_px = (np.asarray(cam_xy) - np.asarray(self.origin_xy)) / r - 0.5
        end_px = (end - np.asarray(self.origin_xy)) / r - 0.5
        tris = np.stack(
            [np.broadcast_to(cam_px, (len(pairs), 2)), end_px[pairs], end_px[pairs + 1]], 1
        )
        tris = np.round(tris).astype(np.int32)
        lo = np.maximum(tris.reshape(-1, 2).min(axis=0), 0)
        hi = np.minimum(tris.reshape(-1, 2).max(axis=0), [self.shape[1] - 1, self.shape[0] - 1])
        (c0, r0), (c1, r1) = lo, hi
        if c1 < c0 or r1 < r0:
            return None
        mask = np.zeros((r1 - r0 + 1, c1 - c0 + 1), dtype=np.uint8)
        # one call per triangle: fillPoly on overlapping polygons fills by parity (holes)
        for tri in tris - lo:
            cv2.fillConvexPoly(mask, tri, 1)
        return mask.astype(bool), int(r0), int(c0)

    def _add_free(self, fan: np.ndarray, r0: int, c0: int) -> None:
        r1, c1 = r0 + fan.shape[0] - 1, c0 + fan.shape[1] - 1
        self.known_free[r0 : r1 + 1, c0 : c1 + 1] |= fan
        self.explored[r0 : r1 + 1, c0 : c1 + 1] |= fan
        self._grow(r0, c0, r1, c1)

    def add_detected(
        self, points_world: np.ndarray, cam_xy: tuple[float, float], floor_z_m: float
    ) -> None:
        """Depth points (N, 3, world meters) seen from cam_xy that fell inside a detection's
        mask: those in the obstacle band and range count as detected (see
        GridConfig.detected_depth_votes; integrate counted them as obstacle hits)."""
        c = self.config
        if not c.detected_depth_votes or len(points_world) == 0:
            return
        h = points_world[:, 2] - floor_z_m
        rng = np.hypot(points_world[:, 0] - cam_xy[0], points_world[:, 1] - cam_xy[1])
        keep = (h > c.obstacle_band_m[0]) & (h < c.obstacle_band_m[1]) & (rng <= c.max_range_m)
        rows, cols, inside = self.cells_of(points_world[keep])
        np.add.at(self.detected_hits, (rows[inside], cols[inside]), 1)
        self.version += 1

    def integrate_floor_scan(self, scan: FloorScan) -> None:
        """Add a floor scan: free floor up to each ray's end (a cell short of an obstacle's
        foot), a hit where a ray ended at one, a pass in every free cell."""
        cam = np.asarray(scan.cam_xy, dtype=np.float64)
        d = scan.end_xy - cam[None, :]
        n = np.linalg.norm(d, axis=1, keepdims=True)
        short = np.where(scan.hit[:, None], np.maximum(n - self.config.resolution_m, 0.0), n)
        end = cam[None, :] + d * short / np.maximum(n, 1e-9)
        fan = self._fill_fan(cam, end, scan.valid)
        if fan is not None:
            mask, r0, c0 = fan
            self.floor_passes[r0 : r0 + mask.shape[0], c0 : c0 + mask.shape[1]] += mask
            self._add_free(mask, r0, c0)
        rows, cols, inside = self.cells_of(scan.end_xy[scan.hit])
        np.add.at(self.floor_hits, (rows[inside], cols[inside]), 1)
        self._grow_cells(rows[inside], cols[inside])

    def mark_footprint(self, x_m: float, y_m: float, radius_m: float) -> None:
        """The robot stands here: its footprint is free and explored."""
        r = self.config.resolution_m
        row, col = self.to_cell(x_m, y_m)
        k = max(1, int(radius_m / r))
        h, w = self.shape
        win = (
            slice(max(row - k, 0), min(row + k + 1, h)),
            slice(max(col - k, 0), min(col + k + 1, w)),
        )
        rr, cc = np.mgrid[win]
        fp = (rr - row) ** 2 + (cc - col) ** 2 <= k * k
        self.known_free[win] |= fp
        self.explored[win] |= fp
        self.blocked[win] &= ~fp
        self.floor_hits[win][fp] = 0  # the robot stands here: no obstacle's foot
        if self.config.stood_margin_m is not None:
            # nor anything else in the body's height band: depth that put points here was
            # wrong, and the body radius inflated them round the robot until it was boxed in
            ks = (radius_m - self.config.stood_margin_m) / r
            self.stood[win] |= (rr - row) ** 2 + (cc - col) ** 2 <= ks * ks
        # the centre's path since the last pose: physically traversible whatever the map says
        if (
            self._last_cell is not None
            and max(abs(self._last_cell[0] - row), abs(self._last_cell[1] - col)) <= 20
        ):
            line = np.zeros(self.shape, dtype=np.uint8)
            cv2.line(line, (self._last_cell[1], self._last_cell[0]), (col, row), 1, 1)
            self.visited |= line.astype(bool)
        if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
            self.visited[row, col] = True
        self._last_cell = (row, col)
        self._grow(row - k, col - k, row + k, col + k)

    def mark_blocked_ahead(
        self, x_m: float, y_m: float, yaw_rad: float, radius_m: float, arc_rad: float = 0.0
    ) -> None:
        """A move was blocked by something unseen: it touches the front of the body, straight
        ahead or, with arc_rad, anywhere within +-arc_rad / 2 of it (all of that is marked)."""
        d = radius_m + self.config.resolution_m
        n = 1 + 2 * math.ceil(d * arc_rad / 2 / self.config.resolution_m)
        for a in np.linspace(yaw_rad - arc_rad / 2, yaw_rad + arc_rad / 2, n):
            row, col = self.to_cell(x_m + d * math.cos(a), y_m + d * math.sin(a))
            if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
                self.blocked[row, col] = True
        self.version += 1

    def clear_blocked(self) -> int:
        """Forget the collision marks (the vision-made obstacle map stays); returns how many
        there were. A mark sits where the body's front would have been, not where the
        contact was, so marks left by brushing a door jamb can close the doorway itself."""
        n = int(self.blocked.sum())
        if n:
            self.blocked[:] = False
            self.version += 1
        return n

    def frontiers(self, use_prior: bool = True) -> list[Frontier]:
        """Clusters of explored free cells that touch unexplored cells; with use_prior, what
        a prior map observed counts as explored."""
        rs, cs = self.window(0.2)
        known = self.explored[rs, cs] | self.known_free[rs, cs]
        if use_prior and self.has_prior:
            known |= self.prior_seen[rs, cs]
        free = known & ~self.obstacle[rs, cs]
        near_unknown = cv2.dilate((~known).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        front = free & near_unknown
        n, labels, stats, cents = cv2.connectedComponentsWithStats(
            front.astype(np.uint8), connectivity=8
        )
        rows, cols = np.nonzero(labels)
        lab = labels[rows, cols]
        order = np.argsort(lab, kind="stable")
        rows, cols, lab = rows[order], cols[order], lab[order]
        starts = np.searchsorted(lab, np.arange(1, n + 1))
        out = []
        for k in range(1, n):
            if stats[k, cv2.CC_STAT_AREA] < self.config.frontier_min_cells:
                continue
            r, c = rows[starts[k - 1] : starts[k]], cols[starts[k - 1] : starts[k]]
            cx, cy = cents[k]
            i = int(np.argmin((c - cx) ** 2 + (r - cy) ** 2))
            cell = (int(r[i]) + rs.start, int(c[i]) + cs.start)
            out.append(
                Frontier(np.stack([r + rs.start, c + cs.start], 1), cell, self.to_world(*cell))
            )
        return out

    def explored_area_m2(self) -> float:
        return float(self.explored.sum()) * self.config.resolution_m**2
