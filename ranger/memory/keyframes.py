"""Bounded keyframe memory bank.

RANGER's paper names keyframe accumulation as its main limitation; this bank never grows
past `max_keyframes`. When full, the most redundant keyframe is dropped: the one whose
pose is closest to another kept keyframe (distance = translation in meters + 0.5 m per
radian of viewing-direction change), ties going to the older one. What it contributed to
the grids and the object map stays there; only its thumbnail, points and embedding go.

With keep_images (the model presets), a keyframe also keeps its RGB at image_width_px and
its point map, so that a later goal the detector was never prompted with can be looked for
in the memory without moving (about 0.5 MB a keyframe at 320 px).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.geometry.base import PointMap
from ranger.perception.base import Detection, strip_edges


@dataclass(frozen=True, eq=False)
class Keyframe:
    """A keyframe: small RGB thumbnail, pose, confident world points (subsampled, meters),
    image embedding, the detections made on it and the queries the detector was prompted
    with; image and point_map only when the memory keeps images. strip_embeddings: (S, dim)
    embeddings of the view's S vertical strips, left to right, and point_strips: (N,) the
    strip each of points_world was seen in (the value map projects each strip's similarity
    through its own points; None: the whole view's embedding for all of them)."""

    index: int
    frame_index: int
    thumbnail: np.ndarray
    T_world_cam: np.ndarray
    points_world: np.ndarray
    embedding: np.ndarray
    detections: tuple[Detection, ...]
    prompted: frozenset[str] = frozenset()
    image: np.ndarray | None = None
    point_map: PointMap | None = None
    strip_embeddings: np.ndarray | None = None
    point_strips: np.ndarray | None = None


@dataclass(frozen=True)
class MemoryConfig:
    """Bound on the bank, thumbnail size (px), points kept per keyframe, and whether the
    RGB (at image_width_px) and point map are kept for detecting new goals later;
    value_strips: vertical strips of each keyframe embedded on their own for the value map
    (a doorway at one side of the view gets the value of what is seen through it, not of
    the whole view; 1: the whole view only)."""

    max_keyframes: int = 300
    thumbnail_px: tuple[int, int] = (80, 60)
    points_per_keyframe: int = 1500
    keep_images: bool = False
    image_width_px: int = 320
    value_strips: int = 3


def point_strips(
    points_world: np.ndarray, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, n: int
) -> np.ndarray:
    """(N,) int8: which of n vertical strips of the image (strip_edges, as the embedders cut
    them) each world point (meters) projects into; points off the side go to the nearest."""
    cam = (points_world.astype(np.float64) - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
    u = intrinsics.fx * cam[:, 0] / np.maximum(cam[:, 2], 1e-6) + intrinsics.cx
    k = np.searchsorted(strip_edges(intrinsics.width, n), u, side="right") - 1
    return np.clip(k, 0, n - 1).astype(np.int8)


class KeyframeMemory:
    """Keyframes in insertion order, at most config.max_keyframes of them."""

    def __init__(self, config: MemoryConfig | None = None) -> None:
        self.config = config or MemoryConfig()
        if self.config.max_keyframes < 2:
            raise ValueError("max_keyframes must be >= 2")
        if self.config.value_strips < 1:
            raise ValueError("value_strips must be >= 1")
        self._kfs: list[Keyframe] = []
        self._next = 0
        self.dropped = 0

    def __len__(self) -> int:
        return len(self._kfs)

    def __iter__(self) -> Iterator[Keyframe]:
        return iter(list(self._kfs))

    def next_index(self) -> int:
        return self._next

    def add(self, kf: Keyframe) -> None:
        self._kfs.append(kf)
        self._next = max(self._next, kf.index + 1)
        if len(self._kfs) > self.config.max_keyframes:
            self._drop_most_redundant()

    def update(self, kf: Keyframe) -> None:
        """Put kf in place of the kept keyframe with the same index (if it is still kept)."""
        for i, k in enumerate(self._kfs):
            if k.index == kf.index:
                self._kfs[i] = kf
                return

    def _drop_most_redundant(self) -> None:
        T = np.stack([k.T_world_cam for k in self._kfs])
        t, z = T[:, :3, 3], T[:, :3, 2]
        d = np.linalg.norm(t[:, None] - t[None], axis=-1) + 0.5 * np.arccos(
            np.clip(z @ z.T, -1.0, 1.0)
        )
        np.fill_diagonal(d, np.inf)
        nearest = d.min(axis=1)
        nearest[-1] = np.inf  # never drop the newest
        del self._kfs[int(np.argmin(nearest))]  # argmin takes the first (oldest) on ties
        self.dropped += 1
