"""Small triangle-mesh primitives and a builder that tags every face."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def box(
    size: tuple[float, float, float], center: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box: (8, 3) vertices and (12, 3) outward-wound triangles."""
    sx, sy, sz = (s / 2.0 for s in size)
    cx, cy, cz = center
    v = np.array(
        [
            [cx + dx * sx, cy + dy * sy, cz + dz * sz]
            for dz in (-1, 1)
            for dy in (-1, 1)
            for dx in (-1, 1)
        ],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 2, 1], [1, 2, 3],  # bottom
            [4, 5, 6], [5, 7, 6],  # top
            [0, 1, 4], [1, 5, 4],  # -y
            [2, 6, 3], [3, 6, 7],  # +y
            [0, 4, 2], [2, 4, 6],  # -x
            [1, 3, 5], [3, 7, 5],  # +x
        ],
        dtype=np.int64,
    )  # fmt: skip
    return v, f


def frustum(
    r_bottom: float,
    r_top: float,
    height: float,
    base_center: tuple[float, float, float],
    segments: int = 12,
) -> tuple[np.ndarray, np.ndarray]:
    """Capped truncated cone (cylinder when radii are equal) standing on base_center."""
    a = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    cx, cy, cz = base_center
    ring_b = np.stack(
        [cx + r_bottom * np.cos(a), cy + r_bottom * np.sin(a), np.full(segments, cz)], 1
    )
    ring_t = np.stack(
        [cx + r_top * np.cos(a), cy + r_top * np.sin(a), np.full(segments, cz + height)], 1
    )
    v = np.vstack([ring_b, ring_t, [[cx, cy, cz]], [[cx, cy, cz + height]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    nb, nt = 2 * segments, 2 * segments + 1
    sides = np.concatenate(
        [np.stack([i, j, i + segments], 1), np.stack([j, j + segments, i + segments], 1)]
    )
    bottom = np.stack([np.full(segments, nb), j, i], 1)
    top = np.stack([np.full(segments, nt), i + segments, j + segments], 1)
    return v, np.concatenate([sides, bottom, top]).astype(np.int64)


def ellipsoid(
    radii: tuple[float, float, float], center: tuple[float, float, float], n: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """UV ellipsoid with n latitude bands and 2n longitude segments."""
    lat = np.linspace(0.0, math.pi, n + 1)[1:-1]
    lon = np.linspace(0.0, 2.0 * math.pi, 2 * n, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    ring = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], -1).reshape(
        -1, 3
    )
    v = np.vstack([[[0, 0, 1]], ring, [[0, 0, -1]]]) * np.asarray(radii) + np.asarray(center)
    m = 2 * n
    faces = []
    for k in range(m):
        faces.append([0, 1 + k, 1 + (k + 1) % m])
    for b in range(n - 2):
        for k in range(m):
            a0, a1 = 1 + b * m + k, 1 + b * m + (k + 1) % m
            b0, b1 = a0 + m, a1 + m
            faces += [[a0, b0, a1], [a1, b0, b1]]
    last = len(v) - 1
    base = 1 + (n - 2) * m
    for k in range(m):
        faces.append([last, base + (k + 1) % m, base + k])
    return v, np.asarray(faces, dtype=np.int64)


@dataclass
class Part:
    """One primitive in a local frame, with the name of its material."""

    vertices: np.ndarray
    triangles: np.ndarray
    material: str


def transform_parts(
    parts: list[Part], yaw_rad: float, offset: tuple[float, float, float]
) -> list[Part]:
    """Rotate parts about z by yaw_rad, then translate by offset (meters)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    off = np.asarray(offset)
    return [Part(p.vertices @ R.T + off, p.triangles, p.material) for p in parts]


@dataclass
class MeshBuilder:
    """Accumulates parts into one mesh with per-face material and instance ids."""

    material_index: dict[str, int]
    _vertices: list[np.ndarray] = field(default_factory=list)
    _triangles: list[np.ndarray] = field(default_factory=list)
    _materials: list[np.ndarray] = field(default_factory=list)
    _instances: list[np.ndarray] = field(default_factory=list)
    _num_vertices: int = 0
    _num_faces: int = 0

    @property
    def num_faces(self) -> int:
        return self._num_faces

    def add(self, parts: list[Part], instance_id: int) -> tuple[int, int]:
        """Append parts as one instance; returns the [start, end) face range they occupy."""
        start = self._num_faces
        for p in parts:
            self._vertices.append(p.vertices)
            self._triangles.append(p.triangles + self._num_vertices)
            n = len(p.triangles)
            self._materials.append(np.full(n, self.material_index[p.material], dtype=np.int16))
            self._instances.append(np.full(n, instance_id, dtype=np.int32))
            self._num_vertices += len(p.vertices)
            self._num_faces += n
        return start, self._num_faces

    def build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.concatenate(self._vertices).astype(np.float64),
            np.concatenate(self._triangles).astype(np.int32),
            np.concatenate(self._materials),
            np.concatenate(self._instances),
        )
