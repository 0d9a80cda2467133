"""Rendering: analytic depth on a box room, determinism, privileged images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ranger.camera import CameraIntrinsics, T_world_cam_from_agent
from ranger.envs.sim.categories import category_id
from ranger.envs.sim.renderer import Renderer
from tests.helpers import box_room_scene


def test_projection_into_the_image() -> None:
    """Pixel rays project back to their pixels; points behind, too near or off the side
    are not in the image."""
    intr = CameraIntrinsics.from_hfov(64, 48, 90.0)
    rays = intr.pixel_rays()
    uv = intr.project(rays * 2.0)
    v, u = np.mgrid[0:48, 0:64]
    assert np.allclose(uv, np.stack([u.ravel() + 0.5, v.ravel() + 0.5], axis=1))
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.05], [1.5, 0.0, 1.0]])
    assert intr.in_image(pts).tolist() == [True, False, False, False]
    assert intr.in_image(pts, min_depth_m=0.01).tolist() == [True, False, True, False]


def test_depth_matches_analytic_box_room() -> None:
    scene = box_room_scene((4.0, 3.0, 2.5))
    intr = CameraIntrinsics.from_hfov(160, 120, 79.0)
    r = Renderer(scene, intr)
    # camera at (2, 1.5, 0.88) looking along +x: the wall x=4 is 2 m away in z-depth everywhere
    out = r.render(T_world_cam_from_agent(2.0, 1.5, 0.0, 0.0, 0.88))
    front = out.instance_ids == 3
    assert front.sum() > 0.3 * front.size
    assert np.allclose(out.depth_m[front], 2.0, atol=1e-4)
    # floor pixels: z-depth = h * fy / (v - cy) for a level camera
    floor = out.instance_ids == 0
    v = np.arange(intr.height)[:, None] + 0.5 + np.zeros((1, intr.width))
    expected = 0.88 * intr.fy / (v - intr.cy)
    assert floor.sum() > 100
    assert np.allclose(out.depth_m[floor], expected[floor], rtol=1e-4)
    assert (out.category_ids[floor] == category_id("floor")).all()
    # turned 90 degrees left the camera faces the wall y=3, 1.5 m away
    out = r.render(T_world_cam_from_agent(2.0, 1.5, math.pi / 2, 0.0, 0.88))
    side = out.instance_ids == 5
    assert np.allclose(out.depth_m[side], 1.5, atol=1e-4)


def test_pitch_moves_the_horizon() -> None:
    scene = box_room_scene()
    r = Renderer(scene, CameraIntrinsics.from_hfov(80, 60, 79.0))
    level = r.render(T_world_cam_from_agent(2.0, 1.5, 0.0, 0.0, 0.88))
    down = r.render(T_world_cam_from_agent(2.0, 1.5, 0.0, -math.radians(30), 0.88))
    assert (down.instance_ids == 0).sum() > (level.instance_ids == 0).sum()


def test_render_is_deterministic_and_textured(small_world) -> None:  # type: ignore[no-untyped-def]
    w = small_world
    rows, cols = np.nonzero(w.navgrid.navigable)
    x, y = w.navgrid.to_world(rows[len(rows) // 2], cols[len(cols) // 2])
    T = T_world_cam_from_agent(float(x), float(y), 0.3, 0.0, 0.88)
    a, b = w.renderer.render(T), w.renderer.render(T)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth_m, b.depth_m)
    assert a.rgb.shape == (120, 160, 3) and a.rgb.dtype == np.uint8
    # a view is not a flat colour: there is texture for feature tracking
    assert a.rgb.std() > 8
    assert len(np.unique(a.rgb.reshape(-1, 3), axis=0)) > 500
    assert np.isfinite(a.depth_m).all()
    assert (a.instance_ids >= 0).all()


def test_strided_labels_are_exact_at_their_pixels(small_world) -> None:  # type: ignore[no-untyped-def]
    """render_labels(stride=2) casts a quarter of the rays: exact at even pixels, each
    repeated over its 2 x 2 block, so only edges differ."""
    w = small_world
    rows, cols = np.nonzero(w.navgrid.navigable)
    x, y = w.navgrid.to_world(rows[len(rows) // 3], cols[len(cols) // 3])
    T = T_world_cam_from_agent(float(x), float(y), 1.1, 0.0, 0.88)
    full, half = w.renderer.render_labels(T), w.renderer.render_labels(T, stride=2)
    for name in ("depth_m", "instance_ids", "category_ids"):
        a, b = getattr(full, name), getattr(half, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert np.array_equal(a[::2, ::2], b[::2, ::2]), name
        assert np.array_equal(b[1::2, 1::2], b[::2, ::2]), name
    assert (full.instance_ids == half.instance_ids).mean() > 0.97
    with pytest.raises(ValueError, match="stride"):
        w.renderer.render_labels(T, stride=0)


def test_render_labels_match_the_full_render(small_world) -> None:  # type: ignore[no-untyped-def]
    """The labels-only pass (a tour video's ground truth) gives render's depth and ids
    exactly, misses included (from outside the box room, looking away from it)."""
    w = small_world
    rows, cols = np.nonzero(w.navgrid.navigable)
    for k, (yaw, pitch) in enumerate([(0.3, 0.0), (2.0, -0.5), (-1.0, 0.5)]):
        i = (k + 1) * len(rows) // 4
        x, y = w.navgrid.to_world(rows[i], cols[i])
        T = T_world_cam_from_agent(float(x), float(y), yaw, pitch, 0.88)
        full, labels = w.renderer.render(T), w.renderer.render_labels(T)
        for name in ("depth_m", "instance_ids", "category_ids"):
            a, b = getattr(full, name), getattr(labels, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert not hasattr(labels, "rgb")
    scene = box_room_scene()
    r = Renderer(scene, CameraIntrinsics.from_hfov(80, 60, 79.0))
    T = T_world_cam_from_agent(2.0, -5.0, -math.pi / 2, 0.0, 0.88)
    full, labels = r.render(T), r.render_labels(T)
    assert (labels.instance_ids == -1).all() and (labels.category_ids == -1).all()
    assert np.isinf(labels.depth_m).all()
    assert np.array_equal(full.instance_ids, labels.instance_ids)
    assert np.array_equal(full.depth_m, labels.depth_m)
