"""Free space, geodesics, view points and episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.episodes import SceneRef, generate_episodes, load_episodes, save_episodes
from ranger.envs.sim.generator import generate_scene


def test_geodesic_is_at_least_euclidean(small_world) -> None:  # type: ignore[no-untyped-def]
    g = small_world.navgrid
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(g.navigable)
    for _ in range(5):
        k = int(rng.integers(len(rows)))
        tgt = np.zeros(g.shape, bool)
        tgt[rows[k], cols[k]] = True
        field = g.geodesic_field(tgt)
        assert np.isfinite(field[g.navigable]).all()  # one connected free space
        assert not np.isfinite(field[~g.navigable]).any()
        tx, ty = g.to_world(rows[k], cols[k])
        xs, ys = g.to_world(rows, cols)
        eucl = np.hypot(xs - tx, ys - ty)
        # up to the first-order FMM discretisation near the source (< 1 cm)
        assert (field[rows, cols] >= eucl - 0.01).all()
        # FMM is close to Euclidean in open space: neighbours are one cell apart
        assert field[rows[k], cols[k]] == 0.0


def test_geodesic_on_open_grid_is_euclidean() -> None:
    from ranger.envs.sim.navgrid import NavGrid

    n = 81
    ones = np.ones((n, n), bool)
    g = NavGrid((0.0, 0.0), 0.05, ones, ~ones, ones, np.ones((n, n), np.float32))
    tgt = np.zeros((n, n), bool)
    tgt[40, 40] = True
    f = g.geodesic_field(tgt)
    assert f[40, 80] == pytest.approx(2.0, rel=0.03)
    assert f[80, 80] == pytest.approx(2.0 * math.sqrt(2), rel=0.03)


def test_view_points_are_near_and_see_the_object(small_world) -> None:  # type: ignore[no-untyped-def]
    w = small_world
    for cat in ("bed", "toilet"):
        goal = w.goal(cat)
        assert goal.view_points.any(), cat
        rows, cols = np.nonzero(goal.view_points)
        xs, ys = w.navgrid.to_world(rows, cols)
        nearest = np.full(len(xs), np.inf)
        for oid in goal.object_ids:
            o = w.scene.objects[oid]
            dx = np.maximum(np.maximum(o.bbox_min[0] - xs, 0), xs - o.bbox_max[0])
            dy = np.maximum(np.maximum(o.bbox_min[1] - ys, 0), ys - o.bbox_max[1])
            nearest = np.minimum(nearest, np.hypot(dx, dy))
        assert (nearest <= 1.0 + 1e-9).all()
        assert (goal.distance_field[goal.view_points] == 0).all()


def test_episodes_are_reachable_seeded_and_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    scene = generate_scene(SceneConfig(seed=2, num_rooms=5))
    world = SimWorld(scene, SimConfig(camera=CameraConfig(64, 48)))
    ref = SceneRef(seed=2, num_rooms=5)
    eps = generate_episodes(world, ref, 12, seed=0)
    assert eps == generate_episodes(world, ref, 12, seed=0)
    assert eps != generate_episodes(world, ref, 12, seed=1)
    assert {e.category for e in eps} <= set(OBJECTNAV_CATEGORIES)
    assert len({e.category for e in eps}) >= 3
    for e in eps:
        assert world.navgrid.is_navigable(e.start_x_m, e.start_y_m)
        d = world.geodesic_to_goal(e.category, e.start_x_m, e.start_y_m)
        assert math.isfinite(d) and d == pytest.approx(e.geodesic_distance_m, abs=1e-6)
        assert e.geodesic_distance_m >= 1.0
        # view points are within 1 m of an object's box; euclidean is measured to its centre
        half_diag = max(
            math.dist(world.scene.objects[i].bbox_min[:2], world.scene.objects[i].bbox_max[:2]) / 2
            for i in e.goal_object_ids
        )
        assert e.euclidean_distance_m <= e.geodesic_distance_m + 1.0 + half_diag + 0.05
    path = tmp_path / "eps.json"
    save_episodes(path, eps)
    assert load_episodes(path) == eps
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match=r"bad\.json"):
        load_episodes(tmp_path / "bad.json")


def test_episode_generation_fails_clearly_without_goals(small_world) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="no reachable object"):
        generate_episodes(small_world, SceneRef(seed=1), 3, 0, categories=("spaceship",))
