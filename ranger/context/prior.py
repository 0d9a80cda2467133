"""The prior map a contextual video gives, and how it joins a live map.

A PriorMap is everything a preview built, in the video's own frame: grids, fused objects,
memory keyframes (with their image embeddings) and a place index for relocalisation. It is
never changed after it is built, so one preview can serve many episodes. Merging it into a
live map with T_live_prior (planar: both frames have z up and the floor at z = 0) resamples
its grids (nearest cell), moves its objects and keyframes, and adds its index entries.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ranger.context.place import PlaceIndex
from ranger.mapping.grids import OccupancyGrids
from ranger.mapping.object_map import MappedObject
from ranger.memory.keyframes import Keyframe, KeyframeMemory
from ranger.planning.fmm import Pose2D


@dataclass(frozen=True, eq=False)
class PriorMap:
    """What one video gave, in its own frame (see the module docstring).

    Attributes:
        source: the video's path as given.
        frames_read / frames_used: decoded frames, and those kept by motion and processed.
        duration_s: the video's length; seconds: how long the preview took.
        camera_height_m: the video camera's height above the floor.
        trajectory: the video camera's path (its frame).
    """

    source: str
    grids: OccupancyGrids
    objects: tuple[MappedObject, ...]
    keyframes: tuple[Keyframe, ...]
    index: PlaceIndex
    frames_read: int
    frames_used: int
    duration_s: float
    seconds: float
    camera_height_m: float
    trajectory: tuple[Pose2D, ...]

    def objects_per_label(self) -> dict[str, int]:
        return dict(Counter(o.label for o in self.objects).most_common())

    @property
    def mapped_area_m2(self) -> float:
        return self.grids.explored_area_m2()


def _warp(layer: np.ndarray, M: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """layer resampled (nearest cell) through the affine map M: dst pixel -> src pixel."""
    return cv2.warpAffine(
        layer.astype(np.float32),
        M,
        (shape[1], shape[0]),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )


def absorb_grids(dst: OccupancyGrids, src: OccupancyGrids, T_dst_src: np.ndarray) -> None:
    """Add src's obstacle hits that its floor veto kept (and its floor-scan obstacles) to
    dst's prior_hits (obstacles until the robot sees the floor there itself), its blocked
    cells to dst's, and what src observed to dst's prior_seen (frontiers look past it
    first; the robot's own explored map stays its own); src is unchanged."""
    if dst.config.resolution_m != src.config.resolution_m:
        raise ValueError("grids of different resolutions cannot be merged")
    r = dst.config.resolution_m
    # dst cell (col j, row i) centre -> dst world -> src world -> src cell
    T_src_dst = np.linalg.inv(T_dst_src)
    R, t = T_src_dst[:2, :2], T_src_dst[:2, 3]
    ox, oy = dst.origin_xy
    sx, sy = src.origin_xy
    # world_dst = (o + (j + 0.5) r); src pixel = (R world_dst + t - s) / r - 0.5
    A = R  # pixel scale cancels: both grids share r
    b = (R @ np.array([ox + 0.5 * r, oy + 0.5 * r]) + t - np.array([sx, sy])) / r - 0.5
    M = np.hstack([A, b[:, None]]).astype(np.float64)
    shape = dst.shape
    # the video's floor-scan obstacles (walls that monocular depth missed) count as the
    # hits that make an obstacle; the robot's own view of the floor overrides them alike
    floor = np.where(src.floor_obstacle, dst.config.min_hits, 0)
    # only the depth hits that src's own floor scans did not outvote: stray points on
    # open floor would otherwise come back as prior obstacles
    hits = _warp(src.voted_hits() + src.prior_hits + floor, M, shape)
    dst.prior_hits += np.rint(hits).astype(np.int32)
    dst.blocked |= _warp(src.blocked, M, shape) > 0.5
    seen = _warp(src.explored | src.known_free | src.prior_seen, M, shape) > 0.5
    dst.prior_seen |= seen
    dst.has_prior = bool(dst.prior_seen.any())
    rows, cols = np.nonzero(seen)
    if len(rows):
        dst.note_extent(int(rows.min()), int(cols.min()), int(rows.max()), int(cols.max()))


def moved_keyframe(kf: Keyframe, index: int, T_new_old: np.ndarray) -> Keyframe:
    """kf in another frame, renumbered (its point map is in camera coordinates: unchanged)."""
    pts = kf.points_world.astype(np.float64) @ T_new_old[:3, :3].T + T_new_old[:3, 3]
    return replace(
        kf, index=index, T_world_cam=T_new_old @ kf.T_world_cam, points_world=pts.astype(np.float32)
    )


def absorb_keyframes(
    memory: KeyframeMemory, keyframes: tuple[Keyframe, ...], T_dst_src: np.ndarray
) -> list[Keyframe]:
    """Add moved copies of keyframes to memory; returns the copies."""
    out = []
    for kf in keyframes:
        m = moved_keyframe(kf, memory.next_index(), T_dst_src)
        memory.add(m)
        out.append(m)
    return out


def absorb_index(dst: PlaceIndex, src: PlaceIndex, T_dst_src: np.ndarray) -> None:
    for e in src.entries:
        dst.add(e.moved(T_dst_src))


def transforms_agree(a: np.ndarray, b: np.ndarray, meters: float, radians: float) -> bool:
    """Whether two planar frame transforms are within meters and radians of each other."""
    d = np.linalg.inv(a) @ b
    return (
        math.hypot(float(d[0, 3]), float(d[1, 3])) <= meters
        and abs(math.atan2(float(d[1, 0]), float(d[0, 0]))) <= radians
    )
