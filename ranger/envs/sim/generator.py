"""Seeded procedural apartments: floor plan, walls with doors and clutter, furnished rooms.

Placement follows the co-occurrence of real homes: the toilet with a sink and often a
bathtub in the bathroom, the bed with nightstands in a bedroom, the sofa facing a tv over
a coffee table in the living room, chairs around tables and at desks, plants anywhere.
Every category is drawn with a probability, so not every scene has every category.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType

import cv2
import numpy as np

from ranger.envs.sim.categories import RoomType
from ranger.envs.sim.config import SceneConfig
from ranger.envs.sim.furniture import BUILDERS, Furniture
from ranger.envs.sim.furniture import cabinet as build_cabinet
from ranger.envs.sim.furniture import lamp as build_lamp
from ranger.envs.sim.furniture import shelf as build_shelf
from ranger.envs.sim.furniture import sink as build_sink
from ranger.envs.sim.furniture import table as build_table
from ranger.envs.sim.furniture import tv_monitor as build_tv
from ranger.envs.sim.layout import (
    WALL_THICKNESS_M,
    Door,
    FloorPlan,
    Rect,
    WallAxis,
    generate_floor_plan,
)
from ranger.envs.sim.materials import BASE_MATERIALS, SKIRTING, WALL_PAINTS, Material, Pattern
from ranger.envs.sim.primitives import MeshBuilder, Part, box, transform_parts
from ranger.envs.sim.scene import Light, Room, Scene, SceneObject, vec3

DOOR_HEIGHT_M = 2.1
_HALF_T = WALL_THICKNESS_M / 2


class WallSide(StrEnum):
    """A room's wall by the side of the room it bounds: south (y min), east (x max), north
    (y max), west (x min)."""

    SOUTH = "s"
    EAST = "e"
    NORTH = "n"
    WEST = "w"

    @property
    def yaw_rad(self) -> float:
        """The yaw that turns a piece's local +y (its front) into this wall's inward normal."""
        return _SIDE_YAW[self]

    @property
    def opposite(self) -> WallSide:
        return _OPPOSITE[self]

    @property
    def runs_along_x(self) -> bool:
        return self in (WallSide.SOUTH, WallSide.NORTH)


_SIDE_YAW = MappingProxyType(
    {
        WallSide.SOUTH: 0.0,
        WallSide.EAST: math.pi / 2,
        WallSide.NORTH: math.pi,
        WallSide.WEST: -math.pi / 2,
    }
)
_OPPOSITE = MappingProxyType(
    {
        WallSide.SOUTH: WallSide.NORTH,
        WallSide.NORTH: WallSide.SOUTH,
        WallSide.EAST: WallSide.WEST,
        WallSide.WEST: WallSide.EAST,
    }
)


def _uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A uniform draw from [lo, hi]. Where what is placed fills its span exactly (a 0.9 m door
    on a 1.2 m wall interval with its 0.15 m margins: door positions lie on a 5 cm grid), the
    bounds are equal but for rounding, which can leave hi below lo; numpy refuses that, and
    13 of 2,100 scene configurations failed to generate (seed 0 with 3 rooms, seed 166)."""
    return float(rng.uniform(lo, max(lo, hi)))


@dataclass
class _Placed:
    category: str
    parts: list[Part]
    aabb: Rect
    height_m: float
    top_m: float
    yaw: float
    center: tuple[float, float]
    side: WallSide | None
    room_id: int


@dataclass
class _RoomPlanner:
    """Places furniture inside one room's interior without overlaps or blocked doors."""

    room_id: int
    interior: Rect
    rng: np.random.Generator
    keepouts: list[Rect]
    placed: list[_Placed] = field(default_factory=list)

    def _fits(self, r: Rect, margin: float = 0.05, ignore: Sequence[_Placed] = ()) -> bool:
        i = self.interior
        if r.x0 < i.x0 - 1e-6 or r.y0 < i.y0 - 1e-6 or r.x1 > i.x1 + 1e-6 or r.y1 > i.y1 + 1e-6:
            return False
        for k in self.keepouts:
            if _overlap(r, k, 0.0):
                return False
        return all(not _overlap(r, p.aabb, margin) for p in self.placed if p not in ignore)

    def _commit(
        self, f: Furniture, cx: float, cy: float, yaw: float, side: WallSide | None, z: float = 0.0
    ) -> _Placed:
        w, d = _rotated_extent(f.width_m, f.depth_m, yaw)
        p = _Placed(
            f.category,
            transform_parts(f.parts, yaw, (cx, cy, z)),
            Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2),
            f.height_m,
            z + f.height_m,
            yaw,
            (cx, cy),
            side,
            self.room_id,
        )
        self.placed.append(p)
        return p

    def against_wall(
        self, f: Furniture, sides: Sequence[WallSide] | None = None, tries: int = 30
    ) -> _Placed | None:
        sides = list(sides) if sides else list(WallSide)
        i = self.interior
        for _ in range(tries):
            side = sides[int(self.rng.integers(len(sides)))]
            yaw = side.yaw_rad
            w, d = f.width_m, f.depth_m
            off = d / 2 + 0.01
            if side.runs_along_x:
                if i.w < w:
                    continue
                cx = _uniform(self.rng, i.x0 + w / 2, i.x1 - w / 2)
                cy = i.y0 + off if side is WallSide.SOUTH else i.y1 - off
            else:
                if i.h < w:
                    continue
                cy = _uniform(self.rng, i.y0 + w / 2, i.y1 - w / 2)
                cx = i.x1 - off if side is WallSide.EAST else i.x0 + off
            ew, ed = _rotated_extent(w, d, yaw)
            if self._fits(Rect(cx - ew / 2, cy - ed / 2, cx + ew / 2, cy + ed / 2)):
                return self._commit(f, cx, cy, yaw, side)
        return None

    def corner(self, f: Furniture, tries: int = 12) -> _Placed | None:
        i = self.interior
        r = max(f.width_m, f.depth_m) / 2 + 0.03
        for _ in range(tries):
            cx = i.x0 + r if self.rng.random() < 0.5 else i.x1 - r
            cy = i.y0 + r if self.rng.random() < 0.5 else i.y1 - r
            if self._fits(Rect(cx - r, cy - r, cx + r, cy + r)):
                return self._commit(f, cx, cy, self.rng.uniform(0, 2 * math.pi), None)
        return self.free(f, clearance=0.0)

    def free(
        self, f: Furniture, clearance: float = 0.6, yaw: float | None = None, tries: int = 30
    ) -> _Placed | None:
        i = self.interior
        for _ in range(tries):
            y = yaw if yaw is not None else float(self.rng.choice([0.0, math.pi / 2]))
            w, d = _rotated_extent(f.width_m, f.depth_m, y)
            lo_x, hi_x = i.x0 + w / 2 + clearance, i.x1 - w / 2 - clearance
            lo_y, hi_y = i.y0 + d / 2 + clearance, i.y1 - d / 2 - clearance
            if lo_x > hi_x or lo_y > hi_y:
                continue
            cx, cy = self.rng.uniform(lo_x, hi_x), self.rng.uniform(lo_y, hi_y)
            if self._fits(Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2), margin=0.1):
                return self._commit(f, cx, cy, y, None)
        return None

    def beside(self, anchor: _Placed, f: Furniture, right: bool) -> _Placed | None:
        """Next to anchor along the same wall (nightstands by a bed)."""
        c, s = math.cos(anchor.yaw), math.sin(anchor.yaw)
        aw = _local_width(anchor)
        sign = 1.0 if right else -1.0
        along = aw / 2 + f.width_m / 2 + 0.03
        back = _local_depth(anchor) / 2 - f.depth_m / 2
        lx, ly = sign * along, -back
        cx, cy = anchor.center[0] + c * lx - s * ly, anchor.center[1] + s * lx + c * ly
        w, d = _rotated_extent(f.width_m, f.depth_m, anchor.yaw)
        if self._fits(Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2), margin=0.01):
            return self._commit(f, cx, cy, anchor.yaw, anchor.side)
        return None

    def facing(
        self, anchor: _Placed, f: Furniture, gap: float, turn: float = math.pi
    ) -> _Placed | None:
        """In front of anchor at distance gap, turned by `turn` relative to it."""
        c, s = math.cos(anchor.yaw), math.sin(anchor.yaw)
        dist = _local_depth(anchor) / 2 + gap + f.depth_m / 2
        cx, cy = anchor.center[0] - s * dist, anchor.center[1] + c * dist
        yaw = anchor.yaw + turn
        w, d = _rotated_extent(f.width_m, f.depth_m, yaw)
        # a negative gap tucks the object under the anchor (a chair at a desk)
        ignore = [anchor] if gap < 0 else []
        if self._fits(
            Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2), margin=0.05, ignore=ignore
        ):
            return self._commit(f, cx, cy, yaw, None)
        return None

    def on_top(self, anchor: _Placed, f: Furniture, back_offset: float = 0.0) -> _Placed:
        c, s = math.cos(anchor.yaw), math.sin(anchor.yaw)
        ly = -_local_depth(anchor) / 2 + f.depth_m / 2 + back_offset
        cx, cy = anchor.center[0] - s * ly, anchor.center[1] + c * ly
        return self._commit(f, cx, cy, anchor.yaw, anchor.side, z=anchor.top_m)

    def around_table(self, tbl: _Placed, n_chairs: int) -> None:
        tw, td = _local_width(tbl), _local_depth(tbl)
        c, s = math.cos(tbl.yaw), math.sin(tbl.yaw)
        slots = []
        per_side = max(1, round(tw / 0.6))
        for k in range(per_side):
            lx = -tw / 2 + tw * (k + 0.5) / per_side
            slots += [(lx, td / 2 + 0.12, math.pi), (lx, -td / 2 - 0.12, 0.0)]
        slots += [(tw / 2 + 0.12, 0.0, math.pi / 2), (-tw / 2 - 0.12, 0.0, -math.pi / 2)]
        order = self.rng.permutation(len(slots))
        placed = 0
        for idx in order:
            if placed >= n_chairs:
                break
            lx, ly, turn = slots[int(idx)]
            f = BUILDERS["chair"](self.rng)
            # the chair's front (+y local) faces the table
            yaw = tbl.yaw + turn
            ox, oy = -math.sin(yaw) * f.depth_m / 2, math.cos(yaw) * f.depth_m / 2
            cx = tbl.center[0] + c * lx - s * ly - ox
            cy = tbl.center[1] + s * lx + c * ly - oy
            w, d = _rotated_extent(f.width_m, f.depth_m, yaw)
            r = Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2)
            if self._fits(r, margin=0.02, ignore=[tbl]) and not _overlap(r, tbl.aabb, -0.08):
                self._commit(f, cx, cy, yaw, None)
                placed += 1


def _overlap(a: Rect, b: Rect, margin: float) -> bool:
    return (
        a.x0 < b.x1 + margin
        and b.x0 < a.x1 + margin
        and a.y0 < b.y1 + margin
        and b.y0 < a.y1 + margin
    )


def _rotated_extent(w: float, d: float, yaw: float) -> tuple[float, float]:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return w * c + d * s, w * s + d * c


def _local_width(p: _Placed) -> float:
    return p.aabb.w if abs(math.cos(p.yaw)) > 0.5 else p.aabb.h


def _local_depth(p: _Placed) -> float:
    return p.aabb.h if abs(math.cos(p.yaw)) > 0.5 else p.aabb.w


def _chance(rng: np.random.Generator, p: float) -> bool:
    return bool(rng.random() < p)


def _furnish(planner: _RoomPlanner, room_type: RoomType, has_dining: bool) -> None:
    rng = planner.rng
    b = BUILDERS
    if room_type == RoomType.BATHROOM:
        if _chance(rng, 0.97):
            _against_wall_retry(planner, "toilet")
        planner.against_wall(build_sink(rng))
        if _chance(rng, 0.7):
            planner.against_wall(b["bathtub"](rng))
        if _chance(rng, 0.25):
            planner.against_wall(build_cabinet(rng, low=True))
        if _chance(rng, 0.15):
            planner.corner(b["plant"](rng))
    elif room_type == RoomType.BEDROOM:
        bed = _against_wall_retry(planner, "bed")
        if bed is not None:
            for right in (True, False):
                if _chance(rng, 0.75):
                    ns = planner.beside(bed, b["nightstand"](rng), right)
                    if ns is not None and _chance(rng, 0.6):
                        planner.on_top(ns, build_lamp(rng, table_lamp=True), back_offset=0.05)
        if _chance(rng, 0.65):
            planner.against_wall(build_cabinet(rng))
        if _chance(rng, 0.25):
            _desk_corner(planner)
        elif _chance(rng, 0.3):
            planner.corner(b["chair"](rng))
        if _chance(rng, 0.2):
            stand = planner.against_wall(build_cabinet(rng, low=True))
            if stand is not None:
                planner.on_top(stand, build_tv(rng), back_offset=0.1)
        if _chance(rng, 0.35):
            planner.corner(b["plant"](rng))
        if _chance(rng, 0.25):
            planner.against_wall(build_shelf(rng))
    elif room_type == RoomType.LIVING_ROOM:
        sofa = _against_wall_retry(planner, "sofa") if _chance(rng, 0.95) else None
        if sofa is not None:
            if _chance(rng, 0.8):
                planner.facing(sofa, b["coffee_table"](rng), gap=0.4, turn=0.0)
            if _chance(rng, 0.85):
                opposite = (sofa.side or WallSide.SOUTH).opposite
                stand = planner.against_wall(build_cabinet(rng, low=True), sides=[opposite])
                if stand is not None:
                    planner.on_top(stand, build_tv(rng), back_offset=0.1)
        elif _chance(rng, 0.6):
            stand = planner.against_wall(build_cabinet(rng, low=True))
            if stand is not None:
                planner.on_top(stand, build_tv(rng), back_offset=0.1)
        for _ in range(int(rng.integers(0, 3))):
            planner.corner(b["chair"](rng))
        if _chance(rng, 0.6):
            planner.against_wall(build_shelf(rng))
        for _ in range(int(rng.integers(1, 3))):
            planner.corner(b["plant"](rng))
        if _chance(rng, 0.5):
            planner.corner(build_lamp(rng))
        if not has_dining and _chance(rng, 0.35):
            _dining_set(planner, 4)
    elif room_type == RoomType.KITCHEN:
        for _ in range(int(rng.integers(1, 3))):
            planner.against_wall(b["counter"](rng))
        planner.against_wall(build_sink(rng, kitchen=True))
        if _chance(rng, 0.9):
            planner.against_wall(b["fridge"](rng))
        if _chance(rng, 0.5):
            _dining_set(planner, int(rng.integers(2, 5)))
        if _chance(rng, 0.3):
            planner.against_wall(build_cabinet(rng))
        if _chance(rng, 0.25):
            planner.corner(b["plant"](rng))
    elif room_type == RoomType.DINING_ROOM:
        _dining_set(planner, int(rng.integers(4, 7)))
        if _chance(rng, 0.6):
            planner.against_wall(build_cabinet(rng))
        if _chance(rng, 0.5):
            planner.corner(b["plant"](rng))
        if _chance(rng, 0.3):
            planner.against_wall(build_shelf(rng))
    elif room_type == RoomType.OFFICE:
        _desk_corner(planner, monitor_p=0.85)
        if _chance(rng, 0.7):
            planner.against_wall(build_shelf(rng))
        if _chance(rng, 0.4):
            planner.against_wall(build_cabinet(rng))
        if _chance(rng, 0.5):
            planner.corner(b["plant"](rng))
        if _chance(rng, 0.3):
            planner.corner(build_lamp(rng))
        if _chance(rng, 0.15):
            planner.against_wall(b["sofa"](rng))
    elif room_type == RoomType.HALLWAY:
        if _chance(rng, 0.5):
            planner.against_wall(build_cabinet(rng, low=True))
        if _chance(rng, 0.4):
            planner.corner(b["plant"](rng))
        if _chance(rng, 0.3):
            planner.against_wall(build_shelf(rng))


def _against_wall_retry(planner: _RoomPlanner, category: str, builds: int = 4) -> _Placed | None:
    """Key furniture: redraw the piece (sizes vary) until one fits against a wall."""
    for _ in range(builds):
        p = planner.against_wall(BUILDERS[category](planner.rng), tries=40)
        if p is not None:
            return p
    return None


def _dining_set(planner: _RoomPlanner, n_chairs: int) -> None:
    for clearance in (0.6, 0.5, 0.45):
        tbl = planner.free(build_table(planner.rng), clearance=clearance)
        if tbl is not None:
            planner.around_table(tbl, n_chairs)
            return


def _desk_corner(planner: _RoomPlanner, monitor_p: float = 0.5) -> None:
    rng = planner.rng
    d = planner.against_wall(BUILDERS["desk"](rng))
    if d is None:
        return
    if _chance(rng, monitor_p):
        planner.on_top(d, build_tv(rng, on_desk=True), back_offset=0.08)
    planner.facing(d, BUILDERS["chair"](rng), gap=-0.25, turn=math.pi)


class _SceneAssembler:
    """Collects parts into instances and the material table."""

    def __init__(self, materials: list[Material]) -> None:
        self.materials = materials
        self.mesh = MeshBuilder({m.name: i for i, m in enumerate(materials)})
        self.objects: list[SceneObject] = []

    def add_material(self, m: Material) -> None:
        self.mesh.material_index[m.name] = len(self.materials)
        self.materials.append(m)

    def add(self, category: str, room_id: int, parts: list[Part]) -> int:
        oid = len(self.objects)
        start, end = self.mesh.add(parts, oid)
        v = np.concatenate([p.vertices for p in parts])
        lo, hi = v.min(axis=0), v.max(axis=0)
        self.objects.append(
            SceneObject(
                oid,
                category,
                room_id,
                vec3(lo),
                vec3(hi),
                ((start, end),),
            )
        )
        return oid


def _box_part(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float, mat: str) -> Part:
    v, f = box((x1 - x0, y1 - y0, z1 - z0), ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))
    return Part(v, f, mat)


def _wall_parts(
    rect: Rect, doors: list[Door], ceiling: float, mat: str
) -> tuple[list[Part], list[Part], list[tuple[WallSide, float, float]]]:
    """Slabs of one room's walls (inside its rect), door trims, and the free wall intervals."""
    walls, trims, free = [], [], []
    t = _HALF_T
    top = ceiling + 0.02
    edges = {
        WallSide.SOUTH: (WallAxis.Y, rect.y0, rect.x0, rect.x1),
        WallSide.NORTH: (WallAxis.Y, rect.y1, rect.x0, rect.x1),
        WallSide.WEST: (WallAxis.X, rect.x0, rect.y0, rect.y1),
        WallSide.EAST: (WallAxis.X, rect.x1, rect.y0, rect.y1),
    }
    for side, (axis, coord, lo, hi) in edges.items():
        gaps = sorted(
            (d.t0, d.t1)
            for d in doors
            if d.axis is axis
            and abs(d.coord - coord) < 1e-6
            and d.t0 >= lo - 1e-6
            and d.t1 <= hi + 1e-6
        )
        inward = 1.0 if side in (WallSide.SOUTH, WallSide.WEST) else -1.0
        a0, a1 = (coord, coord + inward * t) if inward > 0 else (coord + inward * t, coord)
        cursor = lo
        intervals = []
        for g0, g1 in gaps:
            intervals.append((cursor, g0))
            cursor = g1
        intervals.append((cursor, hi))
        for s0, s1 in intervals:
            if s1 - s0 > 1e-6:
                walls.append(_slab(axis, a0, a1, s0, s1, 0.0, top, mat))
                free.append((side, s0, s1))
        for g0, g1 in gaps:
            walls.append(_slab(axis, a0, a1, g0, g1, DOOR_HEIGHT_M, top, mat))
            # trim protrudes 2 cm into the room around the opening
            b0, b1 = (a1, a1 + 0.02) if inward > 0 else (a0 - 0.02, a0)
            trims.append(
                _slab(axis, b0, b1, g0 - 0.06, g0, 0.0, DOOR_HEIGHT_M + 0.06, "door_frame")
            )
            trims.append(
                _slab(axis, b0, b1, g1, g1 + 0.06, 0.0, DOOR_HEIGHT_M + 0.06, "door_frame")
            )
            trims.append(
                _slab(axis, b0, b1, g0, g1, DOOR_HEIGHT_M, DOOR_HEIGHT_M + 0.06, "door_frame")
            )
    return walls, trims, free


def _slab(
    axis: WallAxis, a0: float, a1: float, s0: float, s1: float, z0: float, z1: float, mat: str
) -> Part:
    """A box across [a0, a1] (wall normal direction) and along [s0, s1]."""
    if axis is WallAxis.Y:
        return _box_part(s0, a0, z0, s1, a1, z1, mat)
    return _box_part(a0, s0, z0, a1, s1, z1, mat)


def _wall_point(rect: Rect, side: WallSide, s: float, depth: float) -> tuple[float, float, float]:
    """(x, y, yaw) of a point on a wall's inner face at `depth` into the room; yaw faces inward."""
    t = _HALF_T + depth
    if side is WallSide.SOUTH:
        return s, rect.y0 + t, side.yaw_rad
    if side is WallSide.NORTH:
        return s, rect.y1 - t, side.yaw_rad
    if side is WallSide.WEST:
        return rect.x0 + t, s, side.yaw_rad
    return rect.x1 - t, s, side.yaw_rad


def _decorate_walls(
    asm: _SceneAssembler,
    rng: np.random.Generator,
    room_id: int,
    rect: Rect,
    free: list[tuple[WallSide, float, float]],
    exterior: set[WallSide],
    placed: list[_Placed],
    room_type: RoomType,
) -> None:
    """Pictures, windows, closet / entrance doors and wall shelves on free wall intervals."""
    used: list[tuple[WallSide, float, float, float, float]] = []  # side, s0, s1, z0, z1

    def blocked(side: WallSide, s0: float, s1: float, z0: float, z1: float) -> bool:
        for us, u0, u1, uz0, uz1 in used:
            if us == side and s0 < u1 + 0.1 and u0 < s1 + 0.1 and z0 < uz1 and uz0 < z1:
                return True
        for p in placed:
            if p.side == side and p.top_m > z0:
                along = (p.aabb.x0, p.aabb.x1) if side.runs_along_x else (p.aabb.y0, p.aabb.y1)
                if s0 < along[1] and along[0] < s1:
                    return True
        return False

    def try_place(
        width: float, z0: float, z1: float, sides: Sequence[WallSide]
    ) -> tuple[WallSide, float] | None:
        cands = [f for f in free if f[0] in sides and f[2] - f[1] >= width + 0.3]
        for _ in range(10):
            if not cands:
                return None
            side, lo, hi = cands[int(rng.integers(len(cands)))]
            s = _uniform(rng, lo + width / 2 + 0.15, hi - width / 2 - 0.15)
            if not blocked(side, s - width / 2, s + width / 2, z0, z1):
                used.append((side, s - width / 2, s + width / 2, z0, z1))
                return side, s
        return None

    def wall_box(
        side: WallSide, s: float, width: float, z0: float, z1: float, depth: float, mat: str
    ) -> Part:
        x, y, yaw = _wall_point(rect, side, s, depth / 2)
        v, f = box((width, depth, z1 - z0), (0.0, 0.0, (z0 + z1) / 2))
        return transform_parts([Part(v, f, mat)], yaw, (x, y, 0.0))[0]

    if exterior and _chance(rng, 0.8):
        w = rng.uniform(0.9, 1.6)
        spot = try_place(w, 0.85, 2.0, sorted(exterior))
        if spot:
            side, s = spot
            parts = [
                wall_box(side, s, w, 0.9, 1.95, 0.012, "window"),
                wall_box(side, s, w + 0.08, 0.86, 0.9, 0.06, "door_frame"),
                wall_box(side, s, w + 0.08, 1.95, 1.99, 0.03, "door_frame"),
            ]
            asm.add("window", room_id, parts)
    door_p = {RoomType.HALLWAY: 0.9, RoomType.BEDROOM: 0.4, RoomType.LIVING_ROOM: 0.3}.get(
        room_type, 0.1
    )
    if _chance(rng, door_p):
        sides = (
            sorted(exterior)
            if room_type in (RoomType.HALLWAY, RoomType.LIVING_ROOM) and exterior
            else list(WallSide)
        )
        spot = try_place(0.9, 0.0, 2.1, sides)
        if spot:
            side, s = spot
            parts = [
                wall_box(side, s, 0.86, 0.0, 2.04, 0.035, "door"),
                wall_box(side, s, 0.98, 0.0, 2.1, 0.015, "door_frame"),
                wall_box(side, s + 0.33, 0.08, 0.98, 1.02, 0.08, "steel"),
            ]
            asm.add("door", room_id, parts)
    for _ in range(int(rng.integers(1, 4))):
        w, h = rng.uniform(0.35, 0.9), rng.uniform(0.35, 0.75)
        z0 = rng.uniform(1.2, 1.55)
        spot = try_place(w, z0, z0 + h, list(WallSide))
        if spot:
            side, s = spot
            frame = "black_plastic" if rng.random() < 0.5 else "wood_dark"
            parts = [
                wall_box(side, s, w + 0.04, z0 - 0.02, z0 + h + 0.02, 0.02, frame),
                wall_box(side, s, w, z0, z0 + h, 0.026, "poster"),
            ]
            asm.add("picture", room_id, parts)
    if room_type != RoomType.BATHROOM and _chance(rng, 0.3):
        f = build_shelf(rng, wall_mounted=True)
        spot = try_place(f.width_m, 1.45, 1.75, list(WallSide))
        if spot:
            side, s = spot
            x, y, yaw = _wall_point(rect, side, s, f.depth_m / 2)
            asm.add("shelf", room_id, transform_parts(f.parts, yaw, (x, y, 1.45)))


def _floor_material(room_id: int, room_type: RoomType, rng: np.random.Generator) -> Material:
    if room_type in (RoomType.BATHROOM, RoomType.KITCHEN):
        c = (0.78, 0.77, 0.74) if rng.random() < 0.5 else (0.52, 0.55, 0.58)
        return Material(
            f"floor_{room_id}",
            Pattern.TILE,
            c,
            (0.35, 0.35, 0.34),
            float(rng.choice([0.3, 0.4, 0.6])),
        )
    light = rng.random() < 0.5
    c1 = (0.62, 0.45, 0.28) if light else (0.42, 0.28, 0.17)
    c2 = (0.50, 0.34, 0.20) if light else (0.30, 0.19, 0.11)
    return Material(f"floor_{room_id}", Pattern.WOOD, c1, c2, float(rng.uniform(0.12, 0.2)))


def build_scene(plan: FloorPlan, ceiling_m: float, rng: np.random.Generator, name: str) -> Scene:
    """Turn a floor plan into a furnished, decorated scene."""
    asm = _SceneAssembler(list(BASE_MATERIALS))
    rooms, lights = [], []
    bounds = plan.bounds
    has_dining = RoomType.DINING_ROOM in plan.types
    for rid, (rect, rtype) in enumerate(zip(plan.rects, plan.types, strict=True)):
        paint = WALL_PAINTS[int(rng.integers(len(WALL_PAINTS)))]
        asm.add_material(Material(f"wall_{rid}", Pattern.PAINT, paint, SKIRTING, 1.0))
        asm.add_material(_floor_material(rid, rtype, rng))
        inner = rect.shrunk(_HALF_T)
        rooms.append(Room(rid, rtype, inner.x0, inner.y0, inner.x1, inner.y1))
        cx, cy = (rect.x0 + rect.x1) / 2, (rect.y0 + rect.y1) / 2
        lights.append(Light((cx, cy, ceiling_m - 0.15), float(rng.uniform(0.8, 1.1)), rid))
        asm.add(
            "floor",
            rid,
            [_box_part(rect.x0, rect.y0, -0.05, rect.x1, rect.y1, 0.0, f"floor_{rid}")],
        )
        room_doors = [d for d in plan.doors if rid in (d.room_a, d.room_b)]
        walls, trims, free = _wall_parts(rect, room_doors, ceiling_m, f"wall_{rid}")
        asm.add("wall", rid, walls + trims)
        keepouts = []
        for d in room_doors:
            if d.axis is WallAxis.Y:
                keepouts.append(Rect(d.t0 - 0.2, d.coord - 1.0, d.t1 + 0.2, d.coord + 1.0))
            else:
                keepouts.append(Rect(d.coord - 1.0, d.t0 - 0.2, d.coord + 1.0, d.t1 + 0.2))
        planner = _RoomPlanner(rid, inner, rng, keepouts)
        _furnish(planner, rtype, has_dining)
        for p in planner.placed:
            asm.add(p.category, rid, p.parts)
        exterior = {
            s
            for s, on in (
                (WallSide.SOUTH, abs(rect.y0 - bounds.y0) < 1e-6),
                (WallSide.NORTH, abs(rect.y1 - bounds.y1) < 1e-6),
                (WallSide.WEST, abs(rect.x0 - bounds.x0) < 1e-6),
                (WallSide.EAST, abs(rect.x1 - bounds.x1) < 1e-6),
            )
            if on
        }
        _decorate_walls(asm, rng, rid, rect, free, exterior, planner.placed, rtype)
    asm.add(
        "ceiling",
        -1,
        [
            _box_part(
                bounds.x0, bounds.y0, ceiling_m, bounds.x1, bounds.y1, ceiling_m + 0.05, "ceiling"
            )
        ],
    )
    v, t, fm, fi = asm.mesh.build()
    return Scene(
        v, t, fm, fi, tuple(asm.materials), tuple(asm.objects), tuple(rooms), tuple(lights), name
    )


def _reachable_rooms(plan: FloorPlan, scene: Scene, radius_m: float) -> bool:
    """Cheap footprint check that furniture leaves every room connected (10 cm raster)."""
    res = 0.05
    b = plan.bounds
    nx, ny = int(math.ceil(b.w / res)), int(math.ceil(b.h / res))
    occ = np.zeros((ny, nx), np.uint8)
    for o in scene.objects:
        if o.category in ("floor", "ceiling", "picture", "window", "door") or o.bbox_min[2] > 1.5:
            continue
        if o.category == "wall":
            continue
        x0, y0 = int((o.bbox_min[0] - b.x0) / res), int((o.bbox_min[1] - b.y0) / res)
        x1, y1 = (
            int(math.ceil((o.bbox_max[0] - b.x0) / res)),
            int(math.ceil((o.bbox_max[1] - b.y0) / res)),
        )
        occ[max(y0, 0) : y1, max(x0, 0) : x1] = 1
    for rect in plan.rects:
        # walls as lines, door gaps opened below
        for x in (rect.x0, rect.x1):
            j = int(round((x - b.x0) / res))
            occ[
                int((rect.y0 - b.y0) / res) : int((rect.y1 - b.y0) / res) + 1, max(j - 1, 0) : j + 1
            ] = 1
        for y in (rect.y0, rect.y1):
            i = int(round((y - b.y0) / res))
            occ[
                max(i - 1, 0) : i + 1, int((rect.x0 - b.x0) / res) : int((rect.x1 - b.x0) / res) + 1
            ] = 1
    for d in plan.doors:
        k = int(round((d.coord - b.x0 if d.axis is WallAxis.X else d.coord - b.y0) / res))
        s0, s1 = (
            int((d.t0 - (b.y0 if d.axis is WallAxis.X else b.x0)) / res),
            int((d.t1 - (b.y0 if d.axis is WallAxis.X else b.x0)) / res),
        )
        if d.axis is WallAxis.X:
            occ[s0 + 1 : s1, max(k - 1, 0) : k + 1] = 0
        else:
            occ[max(k - 1, 0) : k + 1, s0 + 1 : s1] = 0
    free = (
        cv2.distanceTransform((1 - occ).astype(np.uint8), cv2.DIST_L2, 5) * res > radius_m + 0.03
    ).astype(np.uint8)
    _, labels = cv2.connectedComponents(free, connectivity=8)
    seen = set()
    for r in scene.rooms:
        sub = labels[
            int((r.y_min - b.y0) / res) : int((r.y_max - b.y0) / res),
            int((r.x_min - b.x0) / res) : int((r.x_max - b.x0) / res),
        ]
        ids = np.unique(sub[sub > 0])
        if len(ids) == 0:
            return False
        counts = [(int((sub == k).sum()), int(k)) for k in ids]
        seen.add(max(counts)[1])
    return len(seen) == 1


def generate_scene(config: SceneConfig, radius_m: float = 0.18) -> Scene:
    """A seeded apartment; the same config always gives the same scene, byte for byte."""
    rng = np.random.default_rng([config.seed, 0x52414E47])
    n = (
        config.num_rooms
        if config.num_rooms is not None
        else int(rng.choice([3, 4, 4, 5, 5, 6, 6, 7, 8]))
    )
    plan = generate_floor_plan(n, config.room_area_m2, rng)
    for attempt in range(6):
        scene = build_scene(
            plan,
            config.ceiling_height_m,
            np.random.default_rng([config.seed, attempt]),
            f"seed-{config.seed}",
        )
        if _reachable_rooms(plan, scene, radius_m):
            return scene
    return scene
