"""Procedural materials: a pattern kind plus two colours and a scale.

The shading kernel (shading.py) evaluates the pattern at the world-space hit point, so
no texture images are stored; a scene file carries only this small table.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class Pattern(IntEnum):
    SOLID = 0
    PAINT = 1  # mottled wall paint with a dark skirting board at the bottom
    WOOD = 2  # planks with grain
    TILE = 3
    FABRIC = 4
    POSTER = 5  # colour blocks, different per instance
    BOOKS = 6  # rows of book spines, different per instance
    SCREEN = 7
    LEAVES = 8
    PANEL = 9  # cabinet / door panels with grooves
    WINDOW = 10  # sky seen through mullions


@dataclass(frozen=True)
class Material:
    """A procedural material; colours are linear RGB in [0, 1], scale in meters."""

    name: str
    pattern: Pattern
    color: tuple[float, float, float]
    color2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale_m: float = 0.2
    specular: float = 0.0


def _rgb(hex_color: str) -> tuple[float, float, float]:
    h = hex_color.lstrip("#")
    return (int(h[0:2], 16) / 255.0, int(h[2:4], 16) / 255.0, int(h[4:6], 16) / 255.0)


#: Materials every generated scene starts with (room paints and floors are added per scene).
BASE_MATERIALS: tuple[Material, ...] = (
    Material("ceiling", Pattern.PAINT, _rgb("#ecebe6"), _rgb("#ecebe6"), 1.0),
    Material("wood_dark", Pattern.WOOD, _rgb("#5b3a22"), _rgb("#3f2716"), 0.12),
    Material("wood_light", Pattern.WOOD, _rgb("#b98b59"), _rgb("#9c7043"), 0.12),
    Material("porcelain", Pattern.SOLID, _rgb("#f4f4f2"), scale_m=0.5, specular=0.6),
    Material("steel", Pattern.SOLID, _rgb("#b9bcc0"), scale_m=0.3, specular=0.8),
    Material("black_plastic", Pattern.SOLID, _rgb("#1c1c1e"), scale_m=0.3, specular=0.3),
    Material("screen", Pattern.SCREEN, _rgb("#10141c"), _rgb("#2c4f7a"), 0.3, specular=0.7),
    Material("fabric_grey", Pattern.FABRIC, _rgb("#6f7378"), _rgb("#585c61"), 0.05),
    Material("fabric_blue", Pattern.FABRIC, _rgb("#34507a"), _rgb("#263c5e"), 0.06),
    Material("fabric_red", Pattern.FABRIC, _rgb("#8e3b32"), _rgb("#6b2a24"), 0.05),
    Material("fabric_green", Pattern.FABRIC, _rgb("#4f6b3c"), _rgb("#3c522d"), 0.06),
    Material("bedsheet", Pattern.FABRIC, _rgb("#e9e4da"), _rgb("#d8d1c4"), 0.15),
    Material("blanket", Pattern.FABRIC, _rgb("#c98b3a"), _rgb("#7a4d1e"), 0.12),
    Material("pillow", Pattern.SOLID, _rgb("#f2efe8"), scale_m=0.2),
    Material("leaves", Pattern.LEAVES, _rgb("#3f7d32"), _rgb("#22501c"), 0.04),
    Material("terracotta", Pattern.SOLID, _rgb("#b45c36"), scale_m=0.1),
    Material("stone", Pattern.SOLID, _rgb("#8d8a84"), scale_m=0.05, specular=0.4),
    Material("cabinet_white", Pattern.PANEL, _rgb("#e4e1da"), _rgb("#a9a49a"), 0.4),
    Material("cabinet_wood", Pattern.PANEL, _rgb("#8a6140"), _rgb("#4d331f"), 0.45),
    Material("books", Pattern.BOOKS, _rgb("#8a3a2a"), _rgb("#2a2320"), 0.3),
    Material("poster", Pattern.POSTER, _rgb("#f0ede4"), _rgb("#202020"), 0.15),
    Material("door", Pattern.PANEL, _rgb("#d9d3c7"), _rgb("#9d968a"), 0.9),
    Material("door_frame", Pattern.SOLID, _rgb("#f1efe9"), scale_m=0.3),
    Material("window", Pattern.WINDOW, _rgb("#9fc6e8"), _rgb("#f5f5f5"), 0.5),
    Material("lamp_shade", Pattern.FABRIC, _rgb("#f3e6c0"), _rgb("#e3d4a8"), 0.03),
    Material("fridge", Pattern.SOLID, _rgb("#dcdfe2"), scale_m=0.5, specular=0.5),
)

#: Wall paints and floors that rooms draw from.
WALL_PAINTS: tuple[tuple[float, float, float], ...] = tuple(
    _rgb(c)
    for c in (
        "#d9cdb8",
        "#b8c9d0",
        "#d4b8a8",
        "#c3d0b5",
        "#e0dcc8",
        "#c7bfd6",
        "#a9b8a0",
        "#e3c9a1",
    )
)
SKIRTING = _rgb("#5a4a3a")


def material_table(materials: tuple[Material, ...]) -> np.ndarray:
    """(M, 10) float32 table for the shading kernel: pattern, rgb, rgb2, scale, specular, pad."""
    t = np.zeros((len(materials), 10), dtype=np.float32)
    for i, m in enumerate(materials):
        t[i] = (float(m.pattern), *m.color, *m.color2, m.scale_m, m.specular, 0.0)
    return t
