"""Furniture built from primitives, each with a recognisable silhouette.

Every builder returns a Furniture in a local frame: origin at the centre of the footprint
on the floor, x across the object, +y the side a person faces it from (its front), z up.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ranger.envs.sim.primitives import Part, box, ellipsoid, frustum


@dataclass
class Furniture:
    """Parts in the local frame plus the footprint (width along x, depth along y) in meters."""

    category: str
    parts: list[Part]
    width_m: float
    depth_m: float
    height_m: float


def _box(size: tuple[float, float, float], center: tuple[float, float, float], mat: str) -> Part:
    return Part(*box(size, center), mat)


def _legs(w: float, d: float, h: float, r: float, inset: float, mat: str) -> list[Part]:
    parts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            v, f = frustum(r, r, h, (sx * (w / 2 - inset), sy * (d / 2 - inset), 0.0), 8)
            parts.append(Part(v, f, mat))
    return parts


def chair(rng: np.random.Generator) -> Furniture:
    w, d = rng.uniform(0.42, 0.5), rng.uniform(0.44, 0.52)
    seat_h = rng.uniform(0.43, 0.48)
    wood = str(rng.choice(["wood_dark", "wood_light", "black_plastic"]))
    cushion = str(rng.choice(["fabric_red", "fabric_blue", "fabric_grey", "fabric_green"]))
    back_h = rng.uniform(0.38, 0.48)
    parts = _legs(w, d, seat_h - 0.04, 0.018, 0.03, wood)
    parts.append(_box((w, d, 0.04), (0, 0, seat_h - 0.02), wood))
    parts.append(_box((w - 0.04, d - 0.06, 0.03), (0, 0.01, seat_h + 0.015), cushion))
    # backrest: two posts and two slats, at the back (-y)
    for sx in (-1, 1):
        parts.append(
            _box(
                (0.035, 0.035, back_h),
                (sx * (w / 2 - 0.02), -d / 2 + 0.02, seat_h + back_h / 2),
                wood,
            )
        )
    parts.append(_box((w, 0.03, 0.12), (0, -d / 2 + 0.02, seat_h + back_h - 0.06), wood))
    parts.append(_box((w - 0.06, 0.025, 0.07), (0, -d / 2 + 0.02, seat_h + back_h * 0.45), wood))
    return Furniture("chair", parts, w, d, seat_h + back_h)


def sofa(rng: np.random.Generator) -> Furniture:
    seats = int(rng.integers(2, 4))
    w, d = 0.7 * seats + 0.35, rng.uniform(0.85, 0.95)
    fab = str(rng.choice(["fabric_grey", "fabric_blue", "fabric_green", "fabric_red"]))
    base_h, seat_h, back_h, arm_w = 0.22, 0.44, 0.82, 0.17
    parts = _legs(w, d, 0.08, 0.025, 0.06, "wood_dark")
    parts.append(_box((w, d, base_h - 0.08), (0, 0, 0.08 + (base_h - 0.08) / 2), fab))
    inner = w - 2 * arm_w
    cw = inner / seats
    for k in range(seats):
        cx = -inner / 2 + cw * (k + 0.5)
        parts.append(
            _box((cw - 0.02, d - 0.25, seat_h - base_h), (cx, 0.1, (base_h + seat_h) / 2), fab)
        )
        parts.append(
            _box((cw - 0.03, 0.16, back_h - seat_h), (cx, -d / 2 + 0.2, (seat_h + back_h) / 2), fab)
        )
    parts.append(_box((w, 0.14, back_h - base_h), (0, -d / 2 + 0.07, (base_h + back_h) / 2), fab))
    for sx in (-1, 1):
        parts.append(
            _box((arm_w, d, 0.62 - base_h), (sx * (w / 2 - arm_w / 2), 0, (base_h + 0.62) / 2), fab)
        )
    if rng.random() < 0.7:
        parts.append(
            _box((0.4, 0.12, 0.35), (-inner / 2 + 0.25, -d / 2 + 0.33, seat_h + 0.17), "pillow")
        )
    return Furniture("sofa", parts, w, d, back_h)


def bed(rng: np.random.Generator) -> Furniture:
    w = float(rng.choice([0.95, 1.45, 1.65]))
    d = rng.uniform(2.0, 2.1)
    frame = str(rng.choice(["wood_dark", "wood_light"]))
    parts = _legs(w, d, 0.12, 0.03, 0.05, frame)
    parts.append(_box((w, d, 0.16), (0, 0, 0.2), frame))
    parts.append(_box((w - 0.04, d - 0.06, 0.22), (0, 0.02, 0.39), "bedsheet"))
    parts.append(_box((w + 0.02, d * 0.62, 0.05), (0, d / 2 - d * 0.31, 0.52), "blanket"))
    # headboard at the back (-y), pillows in front of it
    parts.append(_box((w + 0.06, 0.06, 0.95), (0, -d / 2 - 0.03 + 0.06, 0.475), frame))
    n_p = 1 if w < 1.2 else 2
    for k in range(n_p):
        px = 0.0 if n_p == 1 else (-w / 4 if k == 0 else w / 4)
        v, f = ellipsoid((min(0.3, w / (2 * n_p) - 0.04), 0.16, 0.07), (px, -d / 2 + 0.28, 0.56), 6)
        parts.append(Part(v, f, "pillow"))
    return Furniture("bed", parts, w + 0.06, d, 0.95)


def toilet(rng: np.random.Generator) -> Furniture:
    w, d = 0.4, 0.68
    parts = []
    # pedestal, bowl (flared), seat ring, lid raised against the tank, tank at the back
    v, f = frustum(0.12, 0.15, 0.25, (0, 0.08, 0.0), 16)
    parts.append(Part(v, f, "porcelain"))
    v, f = ellipsoid((0.19, 0.25, 0.1), (0, 0.1, 0.32), 8)
    parts.append(Part(v, f, "porcelain"))
    v, f = frustum(0.19, 0.19, 0.025, (0, 0.1, 0.4), 16)
    parts.append(Part(v * np.array([1.0, 1.25, 1.0]) + np.array([0, -0.025, 0]), f, "porcelain"))
    parts.append(_box((0.4, 0.18, 0.38), (0, -d / 2 + 0.09, 0.6), "porcelain"))
    parts.append(_box((0.42, 0.2, 0.03), (0, -d / 2 + 0.1, 0.805), "porcelain"))
    parts.append(_box((0.05, 0.02, 0.02), (0.12, -d / 2 + 0.19, 0.74), "steel"))
    parts.append(_box((0.34, 0.03, 0.42), (0, -d / 2 + 0.2, 0.62), "porcelain"))
    return Furniture("toilet", parts, w, d, 0.82)


def tv_monitor(rng: np.random.Generator, on_desk: bool = False) -> Furniture:
    if on_desk:
        w = rng.uniform(0.5, 0.65)
        h = w * 0.6
        stand_h = 0.12
    else:
        w = rng.uniform(0.9, 1.3)
        h = w * 0.58
        stand_h = 0.06
    parts = [
        _box((0.25, 0.18, 0.02), (0, 0, 0.01), "black_plastic"),
        _box((0.05, 0.04, stand_h + 0.05), (0, -0.02, (stand_h + 0.05) / 2), "black_plastic"),
        _box((w, 0.05, h), (0, -0.01, stand_h + h / 2), "black_plastic"),
        _box((w - 0.03, 0.01, h - 0.03), (0, 0.02, stand_h + h / 2), "screen"),
    ]
    return Furniture("tv_monitor", parts, w, 0.2, stand_h + h)


def plant(rng: np.random.Generator) -> Furniture:
    big = rng.random() < 0.6
    pot_r = rng.uniform(0.14, 0.2) if big else rng.uniform(0.09, 0.12)
    pot_h = pot_r * rng.uniform(1.3, 1.7)
    parts = [Part(*frustum(pot_r * 0.75, pot_r, pot_h, (0, 0, 0), 14), "terracotta")]
    top = pot_h
    if big:
        parts.append(Part(*frustum(0.015, 0.012, 0.35, (0, 0, top), 6), "wood_dark"))
        for _ in range(int(rng.integers(4, 7))):
            r = rng.uniform(0.14, 0.22)
            c = (rng.uniform(-0.12, 0.12), rng.uniform(-0.12, 0.12), top + rng.uniform(0.3, 0.75))
            parts.append(Part(*ellipsoid((r, r, r * 1.1), c, 6), "leaves"))
        height = top + 0.95
    else:
        for _ in range(3):
            r = rng.uniform(0.08, 0.12)
            c = (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), top + rng.uniform(0.06, 0.2))
            parts.append(Part(*ellipsoid((r, r, r), c, 6), "leaves"))
        height = top + 0.32
    width = 2 * max(pot_r, 0.32 if big else 0.16)
    return Furniture("plant", parts, width, width, height)


def table(rng: np.random.Generator, coffee: bool = False) -> Furniture:
    if coffee:
        w, d, h = rng.uniform(0.9, 1.2), rng.uniform(0.5, 0.65), 0.42
    else:
        w, d, h = rng.uniform(1.2, 1.8), rng.uniform(0.8, 0.95), 0.75
    mat = str(rng.choice(["wood_light", "wood_dark"]))
    parts = _legs(w, d, h - 0.04, 0.025, 0.06, mat)
    parts.append(_box((w, d, 0.04), (0, 0, h - 0.02), mat))
    if coffee:
        parts.append(_box((w - 0.14, d - 0.14, 0.02), (0, 0, 0.12), mat))
    return Furniture("coffee_table" if coffee else "table", parts, w, d, h)


def sink(rng: np.random.Generator, kitchen: bool = False) -> Furniture:
    w, d = (0.6, 0.5) if not kitchen else (0.7, 0.55)
    parts = []
    if kitchen:
        parts.append(_box((w, d, 0.86), (0, 0, 0.43), "cabinet_white"))
        parts.append(_box((w + 0.02, d + 0.02, 0.04), (0, 0, 0.88), "stone"))
        parts.append(_box((w - 0.2, d - 0.2, 0.02), (0, 0.03, 0.9), "steel"))
    else:
        parts.append(Part(*frustum(0.09, 0.11, 0.72, (0, 0, 0), 12), "porcelain"))
        parts.append(_box((w, d, 0.14), (0, 0, 0.79), "porcelain"))
        parts.append(_box((w - 0.12, d - 0.16, 0.02), (0, 0.03, 0.87), "steel"))
        parts.append(_box((0.42, 0.02, 0.55), (0, -d / 2 + 0.01, 1.35), "steel"))  # mirror
    parts.append(Part(*frustum(0.015, 0.015, 0.22, (0, -d / 2 + 0.07, 0.86), 8), "steel"))
    parts.append(_box((0.03, 0.14, 0.03), (0, -d / 2 + 0.13, 1.06), "steel"))
    return Furniture("sink", parts, w, d, 1.1)


def bathtub(rng: np.random.Generator) -> Furniture:
    w, d, h, t = rng.uniform(1.5, 1.75), 0.75, 0.55, 0.07
    parts = [
        _box((w, d, 0.08), (0, 0, 0.04), "porcelain"),
        _box((w, t, h), (0, d / 2 - t / 2, h / 2), "porcelain"),
        _box((w, t, h), (0, -d / 2 + t / 2, h / 2), "porcelain"),
        _box((t, d, h), (w / 2 - t / 2, 0, h / 2), "porcelain"),
        _box((t, d, h), (-w / 2 + t / 2, 0, h / 2), "porcelain"),
        _box((0.03, 0.15, 0.03), (-w / 2 + 0.1, -d / 2 + 0.1, h + 0.15), "steel"),
        Part(*frustum(0.015, 0.015, 0.16, (-w / 2 + 0.1, -d / 2 + 0.04, h), 8), "steel"),
    ]
    return Furniture("bathtub", parts, w, d, h)


def counter(rng: np.random.Generator) -> Furniture:
    w, d, h = rng.uniform(1.4, 2.4), 0.6, 0.9
    parts = [
        _box((w, d - 0.04, 0.82), (0, -0.02, 0.46), "cabinet_white"),
        _box((w, d - 0.1, 0.05), (0, -0.05, 0.025), "black_plastic"),
        _box((w + 0.02, d + 0.02, 0.04), (0, 0, h - 0.02), "stone"),
    ]
    if rng.random() < 0.6:  # a stove top or a kettle to break the surface
        parts.append(_box((0.55, 0.45, 0.01), (w / 4, 0, h + 0.005), "black_plastic"))
    if rng.random() < 0.7:
        parts.append(Part(*frustum(0.08, 0.07, 0.2, (-w / 3, 0.05, h), 10), "steel"))
    return Furniture("counter", parts, w, d, h)


def cabinet(rng: np.random.Generator, low: bool = False) -> Furniture:
    w = rng.uniform(0.8, 1.6)
    d = rng.uniform(0.4, 0.5)
    h = rng.uniform(0.45, 0.6) if low else rng.uniform(0.85, 1.9)
    mat = str(rng.choice(["cabinet_white", "cabinet_wood"]))
    parts = [
        _box((w, d, h - 0.05), (0, 0, 0.05 + (h - 0.05) / 2), mat),
        _box((w - 0.02, d - 0.05, 0.05), (0, -0.02, 0.025), "black_plastic"),
    ]
    n = max(2, round(w / 0.45))
    for k in range(n):
        x = -w / 2 + w * (k + 0.5) / n + (0.16 * w / n if k % 2 == 0 else -0.16 * w / n)
        parts.append(_box((0.02, 0.03, 0.12), (x, d / 2 + 0.015, h * 0.62), "steel"))
    return Furniture("cabinet", parts, w, d, h)


def shelf(rng: np.random.Generator, wall_mounted: bool = False) -> Furniture:
    mat = str(rng.choice(["wood_light", "wood_dark", "cabinet_white"]))
    if wall_mounted:
        w, d, h, rows = rng.uniform(0.8, 1.4), 0.25, 0.04, 1
    else:
        w, d, h = rng.uniform(0.7, 1.2), 0.35, rng.uniform(1.2, 2.0)
        rows = max(3, int(h / 0.38))
    parts = []
    if wall_mounted:
        parts.append(_box((w, d, 0.03), (0, 0, 0.015), mat))
        parts.append(_box((w - 0.1, d - 0.05, 0.24), (0, -0.02, 0.15), "books"))
        return Furniture("shelf", parts, w, d, 0.27)
    t = 0.025
    parts.append(_box((t, d, h), (-w / 2 + t / 2, 0, h / 2), mat))
    parts.append(_box((t, d, h), (w / 2 - t / 2, 0, h / 2), mat))
    parts.append(_box((w, 0.015, h), (0, -d / 2 + 0.0075, h / 2), mat))
    step = h / rows
    for k in range(rows + 1):
        parts.append(
            _box((w - 2 * t, d, t), (0, 0, min(k * step, h - t / 2) + t / 2 * (k == 0)), mat)
        )
        if k < rows and rng.random() < 0.85:
            bw = (w - 2 * t) * rng.uniform(0.5, 0.95)
            bx = -w / 2 + t + bw / 2 + rng.uniform(0, (w - 2 * t) - bw)
            parts.append(
                _box((bw, d - 0.08, step * 0.7), (bx, -0.02, k * step + t + step * 0.35), "books")
            )
    return Furniture("shelf", parts, w, d, h)


def fridge(rng: np.random.Generator) -> Furniture:
    w, d, h = rng.uniform(0.6, 0.75), 0.65, rng.uniform(1.7, 1.95)
    parts = [
        _box((w, d, h), (0, 0, h / 2), "fridge"),
        _box((w + 0.004, d + 0.004, 0.012), (0, 0, h * 0.62), "black_plastic"),
        _box((0.025, 0.04, 0.45), (-w / 2 + 0.06, d / 2 + 0.02, h * 0.8), "steel"),
        _box((0.025, 0.04, 0.35), (-w / 2 + 0.06, d / 2 + 0.02, h * 0.45), "steel"),
    ]
    return Furniture("fridge", parts, w, d, h)


def desk(rng: np.random.Generator) -> Furniture:
    w, d, h = rng.uniform(1.1, 1.5), rng.uniform(0.6, 0.7), 0.74
    mat = str(rng.choice(["wood_light", "wood_dark", "cabinet_white"]))
    parts = [
        _box((w, d, 0.035), (0, 0, h - 0.0175), mat),
        _box((0.03, d - 0.04, h - 0.035), (-w / 2 + 0.015, 0, (h - 0.035) / 2), mat),
        _box((0.4, d - 0.04, h - 0.035), (w / 2 - 0.2, 0, (h - 0.035) / 2), "cabinet_white"),
        _box((w - 0.45, 0.02, 0.3), (-0.2, -d / 2 + 0.03, h - 0.2), mat),
    ]
    for z in (0.2, 0.45):
        parts.append(_box((0.12, 0.02, 0.02), (w / 2 - 0.2, d / 2, z), "steel"))
    return Furniture("desk", parts, w, d, h)


def lamp(rng: np.random.Generator, table_lamp: bool = False) -> Furniture:
    if table_lamp:
        parts = [
            Part(*frustum(0.07, 0.05, 0.03, (0, 0, 0), 10), "steel"),
            Part(*frustum(0.012, 0.012, 0.25, (0, 0, 0.03), 6), "steel"),
            Part(*frustum(0.13, 0.08, 0.17, (0, 0, 0.24), 12), "lamp_shade"),
        ]
        return Furniture("lamp", parts, 0.26, 0.26, 0.41)
    parts = [
        Part(*frustum(0.16, 0.14, 0.03, (0, 0, 0), 12), "black_plastic"),
        Part(*frustum(0.015, 0.015, 1.35, (0, 0, 0.03), 6), "steel"),
        Part(*frustum(0.22, 0.14, 0.28, (0, 0, 1.3), 14), "lamp_shade"),
    ]
    return Furniture("lamp", parts, 0.44, 0.44, 1.58)


def nightstand(rng: np.random.Generator) -> Furniture:
    w, d, h = rng.uniform(0.42, 0.55), 0.4, rng.uniform(0.5, 0.6)
    mat = str(rng.choice(["cabinet_wood", "cabinet_white"]))
    parts = _legs(w, d, 0.08, 0.02, 0.04, "wood_dark")
    parts.append(_box((w, d, h - 0.08), (0, 0, 0.08 + (h - 0.08) / 2), mat))
    parts.append(_box((0.1, 0.02, 0.02), (0, d / 2 + 0.01, h - 0.1), "steel"))
    return Furniture("nightstand", parts, w, d, h)


Builder = Callable[[np.random.Generator], Furniture]

#: The builder of each furniture category (variants are chosen by the room planner).
BUILDERS: Mapping[str, Builder] = MappingProxyType(
    {
        "chair": chair,
        "sofa": sofa,
        "bed": bed,
        "toilet": toilet,
        "tv_monitor": tv_monitor,
        "plant": plant,
        "table": table,
        "coffee_table": lambda rng: table(rng, coffee=True),
        "sink": sink,
        "bathtub": bathtub,
        "counter": counter,
        "cabinet": cabinet,
        "shelf": shelf,
        "fridge": fridge,
        "desk": desk,
        "lamp": lamp,
        "nightstand": nightstand,
    }
)
