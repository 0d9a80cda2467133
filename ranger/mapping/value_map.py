"""Value map: how promising each cell is for a text goal.

V(cell) = max(s_obj, s_img): s_obj is the cosine similarity between the goal embedding and a
fused object's feature, projected through the object's points; s_img the similarity with a
keyframe's image embedding, projected through the keyframe's confident points (with strip
embeddings, each vertical strip's similarity through the points seen in it). Unobserved
cells have no value (NaN).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ranger.mapping.grids import OccupancyGrids
from ranger.mapping.object_map import MappedObject
from ranger.memory.keyframes import Keyframe


class ValueMap:
    """The value map of one goal, updated incrementally as keyframes arrive."""

    def __init__(self, grids: OccupancyGrids, goal_embedding: np.ndarray) -> None:
        self.grids = grids
        self.goal = goal_embedding.astype(np.float32)
        self._img = np.full(grids.shape, np.nan, dtype=np.float32)
        self._seen: set[int] = set()

    def add_keyframes(self, keyframes: Iterable[Keyframe]) -> None:
        for kf in keyframes:
            if kf.index in self._seen:
                continue
            self._seen.add(kf.index)
            rows, cols, ok = self.grids.cells_of(kf.points_world)
            if not ok.any():
                continue
            if kf.strip_embeddings is not None and kf.point_strips is not None:
                s_strip = (kf.strip_embeddings @ self.goal).astype(np.float32)
                np.fmax.at(self._img, (rows[ok], cols[ok]), s_strip[kf.point_strips[ok]])
                continue
            s = float(kf.embedding @ self.goal)
            cur = self._img[rows[ok], cols[ok]]
            self._img[rows[ok], cols[ok]] = np.fmax(cur, s)

    def values(self, objects: Iterable[MappedObject]) -> np.ndarray:
        """(H, W) float32 V = max(s_obj, s_img), NaN where nothing was observed."""
        v = self._img.copy()
        for o in objects:
            rows, cols, ok = self.grids.cells_of(o.points)
            s = float(o.feature @ self.goal)
            v[rows[ok], cols[ok]] = np.fmax(v[rows[ok], cols[ok]], s)
        return v
