"""Procedural scenes: determinism, room types, co-occurrence, categories."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from ranger.envs.sim.categories import DISTRACTOR_CATEGORIES, OBJECTNAV_CATEGORIES, RoomType
from ranger.envs.sim.config import SceneConfig
from ranger.envs.sim.generator import generate_scene


def test_same_seed_same_scene() -> None:
    a = generate_scene(SceneConfig(seed=7))
    b = generate_scene(SceneConfig(seed=7))
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.triangles, b.triangles)
    assert np.array_equal(a.face_instance, b.face_instance)
    assert a.objects == b.objects and a.rooms == b.rooms and a.materials == b.materials
    c = generate_scene(SceneConfig(seed=8))
    assert len(c.vertices) != len(a.vertices) or not np.array_equal(c.vertices, a.vertices)


@pytest.mark.parametrize("n", [3, 5, 8])
def test_room_count_and_types(n: int) -> None:
    s = generate_scene(SceneConfig(seed=n, num_rooms=n))
    assert len(s.rooms) == n
    types = {r.type for r in s.rooms}
    assert {RoomType.LIVING_ROOM, RoomType.BEDROOM, RoomType.BATHROOM} <= types
    for r in s.rooms:
        assert r.x_max - r.x_min >= 2.0 and r.y_max - r.y_min >= 2.0


@pytest.mark.parametrize(("seed", "rooms"), [(0, 3), (166, None), (52, 7)])
def test_a_span_filled_exactly_still_generates(seed: int, rooms: int | None) -> None:
    # regression: a door exactly as wide as its wall interval (less margins) made numpy's
    # uniform draw see hi < lo by a rounding error, and these scenes failed to generate
    s = generate_scene(SceneConfig(seed=seed, num_rooms=rooms))
    assert len(s.rooms) == (rooms or len(s.rooms)) and len(s.objects) > 0


def test_bad_room_count_is_rejected() -> None:
    with pytest.raises(ValueError, match="num_rooms"):
        SceneConfig(num_rooms=9)


def test_objects_follow_home_co_occurrence() -> None:
    allowed = {
        "toilet": {RoomType.BATHROOM},
        "bathtub": {RoomType.BATHROOM},
        "bed": {RoomType.BEDROOM},
        "nightstand": {RoomType.BEDROOM},
        "fridge": {RoomType.KITCHEN},
        "counter": {RoomType.KITCHEN},
        "coffee_table": {RoomType.LIVING_ROOM},
    }
    per_scene: list[set[str]] = []
    instances: Counter[str] = Counter()
    for seed in range(12):
        s = generate_scene(SceneConfig(seed=seed))
        cats = set()
        for o in s.objects:
            if o.category in allowed:
                assert s.rooms[o.room_id].type in allowed[o.category], (seed, o.category)
            cats.add(o.category)
        per_scene.append(cats)
        for c in OBJECTNAV_CATEGORIES:
            instances[c] = max(instances[c], len(s.objects_of(c)))
        # every bathroom with a toilet also has a sink
        for r in s.rooms:
            in_room = {o.category for o in s.objects if o.room_id == r.id}
            if "toilet" in in_room:
                assert "sink" in in_room
    seen = set().union(*per_scene)
    assert set(OBJECTNAV_CATEGORIES) <= seen
    assert len(seen & set(DISTRACTOR_CATEGORIES)) >= 8
    # not every category in every scene, and several instances of some
    assert any(not set(OBJECTNAV_CATEGORIES) <= cats for cats in per_scene)
    assert instances["chair"] >= 2 and instances["plant"] >= 2


def test_object_boxes_contain_their_faces(small_scene) -> None:  # type: ignore[no-untyped-def]
    s = small_scene
    for o in s.objects:
        fids = np.concatenate([np.arange(a, b) for a, b in o.face_ranges])
        assert (s.face_instance[fids] == o.id).all()
        pts = s.vertices[s.triangles[fids].ravel()]
        assert np.allclose(pts.min(0), o.bbox_min) and np.allclose(pts.max(0), o.bbox_max)
    assert set(np.unique(s.face_instance)) == set(range(len(s.objects)))
