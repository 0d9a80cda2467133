"""ORB features and matching (guided by a predicted position, or global with a ratio test)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, eq=False)
class Features:
    """uv: (N, 2) float32 pixel positions at the tracking resolution; desc: (N, 32) uint8 ORB."""

    uv: np.ndarray
    desc: np.ndarray

    def __len__(self) -> int:
        return len(self.uv)


@dataclass(frozen=True)
class FeatureConfig:
    """max_features: ORB keypoints per frame; max_hamming: descriptor distance accepted;
    ratio: best / second-best distance for global matching; levels / patch_px: the scale
    pyramid (factor 1.2 per level) and the descriptor's patch (pixels). Frame-to-frame
    tracking sees little scale change and gets by with a short pyramid and small patches;
    recognising a place from a meter or two further on needs the full pyramid."""

    max_features: int = 600
    fast_threshold: int = 8
    max_hamming: int = 64
    ratio: float = 0.8
    levels: int = 4
    patch_px: int = 15


class OrbExtractor:
    def __init__(self, config: FeatureConfig) -> None:
        self._cfg = config
        self._orb = cv2.ORB_create(  # type: ignore[attr-defined]
            nfeatures=config.max_features,
            scaleFactor=1.2,
            nlevels=config.levels,
            edgeThreshold=config.patch_px,
            patchSize=config.patch_px,
            fastThreshold=config.fast_threshold,
        )

    def __call__(self, gray: np.ndarray) -> Features:
        kps, desc = self._orb.detectAndCompute(gray, None)
        if desc is None or not kps:
            return Features(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8))
        return Features(np.array([k.pt for k in kps], dtype=np.float32), desc)


def descriptor_bits(desc: np.ndarray) -> np.ndarray:
    """(N, 256) float32 0/1 bits of (N, 32) uint8 ORB descriptors."""
    return np.unpackbits(desc, axis=1).astype(np.float32)


def bit_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(len(x), len(y)) Hamming distances between descriptor_bits rows; on 0/1 floats
    |x - y|^2 = |x| + |y| - 2 x.y is exact and one BLAS product."""
    return np.asarray(x.sum(1)[:, None] + y.sum(1)[None, :] - 2.0 * (x @ y.T))


def hamming_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) float32 Hamming distances of packed (N, 32) uint8 descriptors: the
    popcount of the XOR of their four 64-bit words (half the time of bit_distances' BLAS
    product at 600 x 600, the frame-to-frame size; bit_distances stays for large banks)."""
    x = np.ascontiguousarray(a).view(np.uint64)
    y = np.ascontiguousarray(b).view(np.uint64)
    d = np.bitwise_count(x[:, None, 0] ^ y[None, :, 0]).astype(np.uint16)  # 256 needs 9 bits
    for k in range(1, x.shape[1]):
        d += np.bitwise_count(x[:, None, k] ^ y[None, :, k])
    return d.astype(np.float32)


def match_guided(
    ref: Features,
    predicted_uv: np.ndarray,
    cur: Features,
    radius_px: float,
    max_hamming: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (ref_i, cur_j): for each reference feature the closest descriptor among the
    current features within radius_px of where it is predicted, mutually best."""
    if len(ref) == 0 or len(cur) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d = hamming_distances(ref.desc, cur.desc)
    dx = predicted_uv[:, 0, None] - cur.uv[None, :, 0]
    dy = predicted_uv[:, 1, None] - cur.uv[None, :, 1]
    sq = dx * dx + dy * dy  # no (N, M, 2) temporary
    d[~np.isfinite(sq) | (sq > radius_px * radius_px)] = 1e9
    j = d.argmin(axis=1)
    i = np.arange(len(ref))
    ok = d[i, j] <= max_hamming
    back = d.argmin(axis=0)
    ok &= back[j] == i
    return i[ok], j[ok]


def match_global(
    ref: Features, cur: Features, max_hamming: int, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs by descriptor alone: mutual best with the ratio test."""
    if len(ref) < 2 or len(cur) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d = hamming_distances(ref.desc, cur.desc)
    i = np.arange(len(ref))
    j = d.argmin(axis=1)
    best = d[i, j]
    # the runner-up's distance (a tie with the best fails the ratio test, whichever wins)
    second = np.partition(d, 1, axis=1)[:, 1]
    ok = (best <= max_hamming) & (best < ratio * np.maximum(second, 1e-6))
    ok &= d.argmin(axis=0)[j] == i
    return i[ok], j[ok]
