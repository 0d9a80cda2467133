"""Semantic categories of the simulator."""

from __future__ import annotations

from enum import StrEnum


class RoomType(StrEnum):
    BEDROOM = "bedroom"
    BATHROOM = "bathroom"
    KITCHEN = "kitchen"
    LIVING_ROOM = "living_room"
    DINING_ROOM = "dining_room"
    OFFICE = "office"
    HALLWAY = "hallway"


#: The six Habitat ObjectNav goal categories.
OBJECTNAV_CATEGORIES: tuple[str, ...] = ("chair", "bed", "plant", "toilet", "tv_monitor", "sofa")

#: Furniture and fixtures that are never goals in the benchmark but are seen (and confused).
DISTRACTOR_CATEGORIES: tuple[str, ...] = (
    "table",
    "coffee_table",
    "sink",
    "bathtub",
    "counter",
    "cabinet",
    "shelf",
    "fridge",
    "desk",
    "lamp",
    "nightstand",
    "picture",
    "door",
    "window",
)

#: Building structure.
STRUCTURE_CATEGORIES: tuple[str, ...] = ("wall", "floor", "ceiling")

ALL_CATEGORIES: tuple[str, ...] = (
    OBJECTNAV_CATEGORIES + DISTRACTOR_CATEGORIES + STRUCTURE_CATEGORIES
)


def category_id(name: str) -> int:
    """Index of a category in ALL_CATEGORIES; unknown names raise ValueError."""
    try:
        return ALL_CATEGORIES.index(name)
    except ValueError:
        raise ValueError(f"unknown category {name!r}; known: {', '.join(ALL_CATEGORIES)}") from None
