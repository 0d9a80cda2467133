"""Perception contracts shared by the simulator's semantic sensor and real models."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ranger.envs.base import Frame
from ranger.geometry.base import PointMap


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected object: box (x0, y0, x1, y1) in pixels, label text, score in [0, 1]."""

    box_xyxy: tuple[float, float, float, float]
    label: str
    score: float


class Detector(Protocol):
    """Image + text queries -> boxes with labels and scores."""

    def detect(self, frame: Frame, queries: Sequence[str]) -> list[Detection]: ...


@runtime_checkable
class BatchDetector(Detector, Protocol):
    """A detector that also takes several frames per call (the model detectors)."""

    def detect_many(
        self, frames: Sequence[Frame], queries: Sequence[str]
    ) -> list[list[Detection]]: ...


class Segmenter(Protocol):
    """Image + boxes -> one boolean mask (H, W) per detection. point_map is the frame's
    dense geometry when the geometry backend has one (segmenters may use it or not)."""

    def segment(
        self, frame: Frame, detections: Sequence[Detection], point_map: PointMap | None = None
    ) -> list[np.ndarray]: ...


class Embedder(Protocol):
    """Images and texts -> unit vectors in one space (CLIP-like)."""

    @property
    def dim(self) -> int: ...

    def embed_texts(self, texts: Sequence[str]) -> np.ndarray:
        """(N, dim) unit vectors."""
        ...

    def embed_frame(self, frame: Frame) -> np.ndarray:
        """(dim,) unit vector of the whole view."""
        ...

    def embed_regions(self, frame: Frame, masks: Sequence[np.ndarray]) -> np.ndarray:
        """(N, dim) unit vectors of masked regions (crops) of the view."""
        ...

    def embed_strips(self, frame: Frame, n: int) -> np.ndarray:
        """(n, dim) unit vectors of the view cut into n equal vertical strips, left to
        right, each embedded as a view of its own (zero where a strip shows nothing)."""
        ...


def strip_edges(width_px: int, n: int) -> list[int]:
    """Column boundaries of n equal vertical strips of an image width_px wide (n + 1 of them,
    0 to width_px): strip k is the columns edges[k] to edges[k + 1] - 1."""
    return [round(k * width_px / n) for k in range(n + 1)]


class FloorSegmenter(Protocol):
    """Image -> where the floor is: an (H, W) boolean mask (any resolution; the navigator
    samples it at the camera's). Feeds the floor scan (mapping/floor_scan.py)."""

    def segment_floor(self, frame: Frame) -> np.ndarray: ...


@dataclass(frozen=True)
class Perception:
    """The perception parts a navigator is built from (floor: optional, for the floor
    scan of RGB-only presets)."""

    detector: Detector
    segmenter: Segmenter
    embedder: Embedder
    floor: FloorSegmenter | None = None


def normalize(v: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0, v / np.maximum(n, 1e-12), 0.0)


class TextEmbeddingCache:
    """The embeddings of the texts seen most recently (at most max_texts: a server answers
    queries for weeks, and every distinct query text is embedded once). Not thread-safe:
    the embedders call it under their own lock."""

    def __init__(self, dim: int, max_texts: int = 4096) -> None:
        self.dim = dim
        self.max_texts = max(1, max_texts)
        self._vecs: OrderedDict[str, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self._vecs)

    def embed(self, texts: Sequence[str], compute: Callable[[list[str]], np.ndarray]) -> np.ndarray:
        """(N, dim) float32 rows for texts; compute(missing) embeds those not cached."""
        if not texts:
            return np.zeros((0, self.dim), dtype=np.float32)
        unique = list(dict.fromkeys(texts))
        found = {t: self._vecs[t] for t in unique if t in self._vecs}
        todo = [t for t in unique if t not in found]
        if todo:
            found.update(zip(todo, compute(todo), strict=True))
        for t in unique:
            self._vecs[t] = found[t]
            self._vecs.move_to_end(t)
        while len(self._vecs) > self.max_texts:
            self._vecs.popitem(last=False)
        return np.stack([found[t] for t in texts]).astype(np.float32, copy=False)


def pixel_box(box: tuple[float, float, float, float], W: int, H: int) -> tuple[int, int, int, int]:
    """Integer pixel bounds [x0, x1) x [y0, y1) of a float box, clipped to the image."""
    x0, y0, x1, y1 = box
    return (
        int(np.clip(np.floor(x0), 0, W)),
        int(np.clip(np.floor(y0), 0, H)),
        int(np.clip(np.ceil(x1), 0, W)),
        int(np.clip(np.ceil(y1), 0, H)),
    )
