"""Apartment floor plans: rooms by recursive partition, room types, doors between rooms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ranger.envs.sim.categories import RoomType

DOOR_WIDTH_M = 0.9
WALL_THICKNESS_M = 0.1
MIN_ROOM_SIDE_M = 2.2


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle in meters (room outline on the wall centre lines)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.w * self.h

    def shrunk(self, m: float) -> Rect:
        return Rect(self.x0 + m, self.y0 + m, self.x1 - m, self.y1 - m)


class WallAxis(StrEnum):
    """Which coordinate a straight wall holds constant: X for a wall along y (x = const),
    Y for a wall along x (y = const)."""

    X = "x"
    Y = "y"


@dataclass(frozen=True)
class Door:
    """A door opening between two rooms (or an exterior door when room_b is None), in the
    wall at axis = coord (meters); the opening spans [t0, t1] along the wall."""

    room_a: int
    room_b: int | None
    axis: WallAxis
    coord: float
    t0: float
    t1: float


@dataclass(frozen=True)
class FloorPlan:
    rects: tuple[Rect, ...]
    types: tuple[RoomType, ...]
    doors: tuple[Door, ...]

    @property
    def bounds(self) -> Rect:
        return Rect(
            min(r.x0 for r in self.rects),
            min(r.y0 for r in self.rects),
            max(r.x1 for r in self.rects),
            max(r.y1 for r in self.rects),
        )


def _partition(rect: Rect, n: int, rng: np.random.Generator) -> list[Rect]:
    if n == 1:
        return [rect]
    n1 = n // 2 if rng.random() < 0.5 else n - n // 2
    split_x = rect.w >= rect.h * rng.uniform(0.8, 1.25)
    length = rect.w if split_x else rect.h
    frac = n1 / n + rng.uniform(-0.08, 0.08)
    lo, hi = MIN_ROOM_SIDE_M * n1, length - MIN_ROOM_SIDE_M * (n - n1)
    cut = float(np.clip(frac * length, lo, max(lo, hi)))
    cut = round(cut * 20) / 20  # walls on a 5 cm lattice
    if split_x:
        a, b = (
            Rect(rect.x0, rect.y0, rect.x0 + cut, rect.y1),
            Rect(rect.x0 + cut, rect.y0, rect.x1, rect.y1),
        )
    else:
        a, b = (
            Rect(rect.x0, rect.y0, rect.x1, rect.y0 + cut),
            Rect(rect.x0, rect.y0 + cut, rect.x1, rect.y1),
        )
    return _partition(a, n1, rng) + _partition(b, n - n1, rng)


def shared_wall(a: Rect, b: Rect, eps: float = 1e-6) -> tuple[WallAxis, float, float, float] | None:
    """The wall two rooms share: (axis, coord, t_lo, t_hi), or None."""
    for axis, (a_lo, a_hi, b_lo, b_hi), (p0, p1, q0, q1) in (
        (WallAxis.X, (a.x0, a.x1, b.x0, b.x1), (a.y0, a.y1, b.y0, b.y1)),
        (WallAxis.Y, (a.y0, a.y1, b.y0, b.y1), (a.x0, a.x1, b.x0, b.x1)),
    ):
        for c, d in ((a_hi, b_lo), (b_hi, a_lo)):
            if abs(c - d) < eps:
                lo, hi = max(p0, q0), min(p1, q1)
                if hi - lo > eps:
                    return axis, c, lo, hi
    return None


def _assign_types(rects: list[Rect], rng: np.random.Generator) -> list[RoomType]:
    n = len(rects)
    wanted = [RoomType.LIVING_ROOM, RoomType.BEDROOM, RoomType.BATHROOM]
    if n >= 4:
        wanted.append(RoomType.KITCHEN)
    pool = [
        RoomType.BEDROOM,
        RoomType.OFFICE,
        RoomType.DINING_ROOM,
        RoomType.HALLWAY,
        RoomType.BATHROOM,
    ]
    elongated = max(max(r.w, r.h) / min(r.w, r.h) for r in rects) >= 1.8
    while len(wanted) < n:
        t = pool[int(rng.integers(len(pool)))]
        if t in (RoomType.HALLWAY, RoomType.DINING_ROOM, RoomType.OFFICE) and t in wanted:
            continue
        if (t == RoomType.HALLWAY and not elongated) or (
            t == RoomType.BEDROOM and wanted.count(t) >= 3
        ):
            continue
        wanted.append(t)
    types: list[RoomType | None] = [None] * n
    order = sorted(range(n), key=lambda i: rects[i].area)
    free = list(order)
    # bathrooms take the smallest rooms, hallways the most elongated, the living room the largest
    for t in wanted:
        if t == RoomType.BATHROOM:
            i = free[0]
        elif t == RoomType.HALLWAY:
            i = max(free, key=lambda k: max(rects[k].w, rects[k].h) / min(rects[k].w, rects[k].h))
        elif t == RoomType.LIVING_ROOM:
            i = free[-1]
        else:
            continue
        types[i] = t
        free.remove(i)
    rest: list[RoomType] = [
        t for t in wanted if t not in (RoomType.BATHROOM, RoomType.HALLWAY, RoomType.LIVING_ROOM)
    ]
    rest += [RoomType.BATHROOM] * (wanted.count(RoomType.BATHROOM) - 1)
    perm = rng.permutation(len(free))
    for k, i in enumerate(perm):
        types[free[int(i)]] = rest[k]
    return [t if t is not None else RoomType.BEDROOM for t in types]


def _find(parent: list[int], k: int) -> int:
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


def _place_door(
    rng: np.random.Generator, a: int, b: int, wall: tuple[WallAxis, float, float, float]
) -> Door:
    axis, c, lo, hi = wall
    margin = 0.15 + DOOR_WIDTH_M / 2
    mid = rng.uniform(lo + margin, hi - margin)
    mid = round(mid * 20) / 20
    return Door(a, b, axis, c, mid - DOOR_WIDTH_M / 2, mid + DOOR_WIDTH_M / 2)


def generate_floor_plan(num_rooms: int, room_area_m2: float, rng: np.random.Generator) -> FloorPlan:
    """Partition a rectangle into rooms and connect every room by doors (a spanning tree + extras)."""
    for _attempt in range(50):
        area = num_rooms * room_area_m2 * rng.uniform(0.85, 1.15)
        aspect = rng.uniform(1.0, 1.7)
        w = math.sqrt(area * aspect)
        h = area / w
        w, h = round(w * 20) / 20, round(h * 20) / 20
        if rng.random() < 0.5:
            w, h = h, w
        rects = _partition(Rect(0.0, 0.0, w, h), num_rooms, rng)
        if min(min(r.w, r.h) for r in rects) < MIN_ROOM_SIDE_M - 1e-6:
            continue
        types = _assign_types(rects, rng)
        edges = []
        for i in range(num_rooms):
            for j in range(i + 1, num_rooms):
                wall = shared_wall(rects[i], rects[j])
                if wall is not None and wall[3] - wall[2] >= DOOR_WIDTH_M + 0.4:
                    hub = RoomType.LIVING_ROOM in (types[i], types[j]) or RoomType.HALLWAY in (
                        types[i],
                        types[j],
                    )
                    both_bath = types[i] == types[j] == RoomType.BATHROOM
                    weight = rng.random() - 0.6 * hub + 2.0 * both_bath
                    edges.append((weight, i, j, wall))
        edges.sort(key=lambda e: e[0])
        parent = list(range(num_rooms))
        doors: list[Door] = []
        extras = []
        for _wt, i, j, wall in edges:
            ri, rj = _find(parent, i), _find(parent, j)
            if ri != rj:
                parent[ri] = rj
                doors.append(_place_door(rng, i, j, wall))
            else:
                extras.append((i, j, wall))
        if len({_find(parent, k) for k in range(num_rooms)}) != 1:
            continue
        for i, j, wall in extras:
            if RoomType.BATHROOM not in (types[i], types[j]) and rng.random() < 0.3:
                doors.append(_place_door(rng, i, j, wall))
        return FloorPlan(tuple(rects), tuple(types), tuple(doors))
    raise RuntimeError(f"could not lay out {num_rooms} connected rooms")
