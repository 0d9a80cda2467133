"""The scene: one triangle mesh with per-face material and instance ids, plus metadata.

World frame: meters, z up, floor at z = 0.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ranger.envs.sim.categories import STRUCTURE_CATEGORIES, RoomType
from ranger.envs.sim.materials import Material

Vec3 = tuple[float, float, float]


def vec3(values: Iterable[float] | np.ndarray) -> Vec3:
    """Three floats from any length-3 sequence or array."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class Room:
    """An axis-aligned room (interior bounds in meters) and its light."""

    id: int
    type: RoomType
    x_min: float
    y_min: float
    x_max: float
    y_max: float

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x_min + self.x_max) / 2.0, (self.y_min + self.y_max) / 2.0)

    @property
    def area_m2(self) -> float:
        return (self.x_max - self.x_min) * (self.y_max - self.y_min)

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class Light:
    """A point light (position in meters, intensity ~1 is a normal room light)."""

    position: tuple[float, float, float]
    intensity: float
    room_id: int


@dataclass(frozen=True)
class SceneObject:
    """A semantic instance: the faces that belong to it and its axis-aligned box (meters)."""

    id: int
    category: str
    room_id: int
    bbox_min: tuple[float, float, float]
    bbox_max: tuple[float, float, float]
    face_ranges: tuple[tuple[int, int], ...]

    @property
    def is_structure(self) -> bool:
        return self.category in STRUCTURE_CATEGORIES

    @property
    def center(self) -> tuple[float, float, float]:
        return vec3((a + b) / 2.0 for a, b in zip(self.bbox_min, self.bbox_max, strict=True))


@dataclass(frozen=True, eq=False)
class Scene:
    """Geometry + semantics of one apartment.

    Attributes:
        vertices: (V, 3) float64 meters.
        triangles: (T, 3) int32 vertex indices.
        face_material: (T,) int16 index into materials.
        face_instance: (T,) int32 index into objects (every face belongs to one instance).
        materials: procedural material table.
        objects: instances, objects[i].id == i.
        rooms: rooms (may be empty for user scenes).
        lights: point lights.
        name: a human-readable identifier (e.g. "seed-3").
    """

    vertices: np.ndarray
    triangles: np.ndarray
    face_material: np.ndarray
    face_instance: np.ndarray
    materials: tuple[Material, ...]
    objects: tuple[SceneObject, ...]
    rooms: tuple[Room, ...]
    lights: tuple[Light, ...]
    name: str = "scene"

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def objects_of(self, category: str) -> tuple[SceneObject, ...]:
        return tuple(o for o in self.objects if o.category == category)

    def room_at(self, x: float, y: float) -> Room | None:
        for r in self.rooms:
            if r.contains(x, y):
                return r
        return None

    def categories_present(self) -> tuple[str, ...]:
        return tuple(sorted({o.category for o in self.objects if not o.is_structure}))
