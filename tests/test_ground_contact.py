"""Placing detections on the floor by where they touch it (no depth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ranger.camera import CameraIntrinsics, T_world_cam_from_agent
from ranger.mapping.ground_contact import (
    GroundContactConfig,
    SeenFoot,
    depth_contradicts_contact,
    find_floor_contact,
    floor_below,
    foot_ahead,
    stand_on_floor,
)
from ranger.mapping.object_map import ObjectMap, ObjectObservation

INTR = CameraIntrinsics.from_hfov(320, 240, 79.0)
H_CAM = 0.88
ON = GroundContactConfig(enabled=True)


def _world_rays(T: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(h, w, 3) world directions of the camera's pixel rays at resolution shape = (h, w)."""
    h, w = shape
    return INTR.scaled(w, h).pixel_rays().reshape(h, w, 3) @ T[:3, :3].T


def _box_mask(
    T: np.ndarray, x_m: float, y: tuple[float, float], z: tuple[float, float]
) -> np.ndarray:
    """Pixels whose ray meets the face x = x_m of a box spanning y and z (world, meters)."""
    d = _world_rays(T, (INTR.height, INTR.width))
    C = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x_m - C[0]) / d[..., 0]
    p = C + t[..., None] * d
    return (
        (t > 0)
        & (p[..., 1] >= y[0])
        & (p[..., 1] <= y[1])
        & (p[..., 2] >= z[0])
        & (p[..., 2] <= z[1])
    )


@pytest.mark.parametrize(("dist_m", "yaw_deg"), [(2.0, 0.0), (3.5, 10.0), (4.5, -15.0)])
def test_an_object_on_the_floor_is_placed_at_its_contact(dist_m: float, yaw_deg: float) -> None:
    T = T_world_cam_from_agent(0.0, 0.0, math.radians(yaw_deg), 0.0, H_CAM)
    mask = _box_mask(T, dist_m, (-0.3, 0.3), (0.0, 0.8))
    g = find_floor_contact(mask, INTR, T, 0.0, ON)
    assert g is not None
    slab = stand_on_floor(mask, g, 4, INTR, T, 0.0)
    assert slab is not None
    # the face's foot is seen along a slanted ray: the contact lies on the face, a bit
    # off its centre line, so range and points agree with the face to a few percent
    foot = np.median(slab[slab[:, 2] < 0.1], axis=0)
    assert abs(foot[0] - dist_m) < 0.03 * dist_m
    assert np.all(np.abs(slab[:, 0] - dist_m) < 0.05 * dist_m + 0.05)
    assert slab[:, 2].min() >= 0.0
    assert abs(slab[:, 2].max() - 0.8) < 0.08
    assert abs(g.range_m - math.hypot(foot[0], foot[1])) < 0.05
    # where it was seen: on the face's foot, at the range reported
    assert abs(g.xy_m[0] - dist_m) < 0.03 * dist_m and abs(g.xy_m[1]) <= 0.3
    assert math.hypot(*g.xy_m) == pytest.approx(g.range_m)


def test_contact_that_is_not_seen_gives_nothing() -> None:
    T = T_world_cam_from_agent(0.0, 0.0, 0.0, 0.0, H_CAM)
    # too close: its foot is below the image's bottom edge
    assert find_floor_contact(_box_mask(T, 0.9, (-0.3, 0.3), (0.0, 0.8)), INTR, T, 0.0, ON) is None
    # a picture on the wall: its lowest pixel is above the horizon
    assert find_floor_contact(_box_mask(T, 3.0, (-0.3, 0.3), (1.0, 1.4)), INTR, T, 0.0, ON) is None
    # far away: the contact is believed only within max_range_m
    far = _box_mask(T, 7.0, (-0.5, 0.5), (0.0, 0.8))
    assert far.any() and find_floor_contact(far, INTR, T, 0.0, ON) is None
    assert find_floor_contact(np.zeros((240, 320), bool), INTR, T, 0.0, ON) is None


def test_a_scaled_mask_gives_the_same_contact() -> None:
    T = T_world_cam_from_agent(0.0, 0.0, 0.0, 0.0, H_CAM)
    big = CameraIntrinsics.from_hfov(640, 480, 79.0)
    mask = _box_mask(T, 3.0, (-0.3, 0.3), (0.0, 0.8))  # at 320x240, camera at 640x480
    g = find_floor_contact(mask, big, T, 0.0, ON)
    assert g is not None and abs(g.range_m - 3.0) < 0.1


def _floor_mask(T: np.ndarray, x_max_m: float, shape: tuple[int, int]) -> np.ndarray:
    """Pixels (at shape) whose ray meets the floor z = 0 nearer than x = x_max_m."""
    d = _world_rays(T, shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -T[2, 3] / d[..., 2]
    return (d[..., 2] < 0) & (T[0, 3] + t * d[..., 0] < x_max_m)


def test_depth_far_nearer_than_a_seen_contact_is_refused() -> None:
    """Regression: plane-sweep depth put a sofa 4.4 m away at 1 m (a few dozen confident
    matches on a textureless face); its mask stood on floor seen right below it, so the
    contact said 4.4 m. The robot walked up to the phantom and stopped 2.2 m short."""
    T = T_world_cam_from_agent(0.0, 0.0, 0.0, 0.0, H_CAM)
    mask = _box_mask(T, 4.4, (-0.8, 0.8), (0.0, 0.8))
    g = find_floor_contact(mask, INTR, T, 0.0, ON)
    assert g is not None and abs(g.depth_m - 4.4) < 0.2
    floor = _floor_mask(T, 4.4, mask.shape) & ~mask
    assert floor_below(mask, floor, ON)
    # the floor mask may come at another resolution than the detection's
    half = _floor_mask(T, 4.4, (120, 160))
    assert floor_below(mask, half, ON)
    assert depth_contradicts_contact(1.0, g, mask, floor, ON)
    # depth that agrees, or reaches a little in front (a table top over its legs), stands
    assert not depth_contradicts_contact(4.3, g, mask, floor, ON)
    assert not depth_contradicts_contact(3.6, g, mask, floor, ON)
    # no floor seen below the mask (something in front hides its foot), or no floor mask:
    # the contact proves nothing, the depth stands
    assert not floor_below(mask, np.zeros_like(floor), ON)
    assert not depth_contradicts_contact(1.0, g, mask, np.zeros_like(floor), ON)
    assert not depth_contradicts_contact(1.0, g, mask, None, ON)


def _slab(x_m: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[np.full(200, x_m), rng.uniform(-0.3, 0.3, 200), rng.uniform(0, 0.8, 200)]


def _feat() -> np.ndarray:
    v = np.zeros(8, dtype=np.float32)
    v[0] = 1.0
    return v


def test_depth_replaces_a_stand_in_and_a_stand_in_never_moves_depth() -> None:
    m = ObjectMap()
    (a,) = m.update([ObjectObservation("chair", 0.8, _slab(3.3), _feat(), 3.3)], 0)
    o = m.get(a)
    assert o is not None and o.contact_range_m == 3.3
    # depth sees it 0.3 m nearer (within the stand-in's 10% tolerance): one object, on depth
    (b,) = m.update([ObjectObservation("chair", 0.8, _slab(3.0, 1), _feat())], 1)
    assert b == a and o.contact_range_m is None
    assert abs(float(o.points[:, 0].mean()) - 3.0) < 0.01
    # a later stand-in of it counts as a detection but leaves the depth-backed points
    (c,) = m.update([ObjectObservation("chair", 0.8, _slab(3.2, 2), _feat(), 3.2)], 2)
    assert c == a and o.n_detections == 3
    assert abs(float(o.points[:, 0].mean()) - 3.0) < 0.01


def test_nearer_stand_ins_replace_farther_ones() -> None:
    m = ObjectMap()
    (a,) = m.update([ObjectObservation("chair", 0.8, _slab(4.2), _feat(), 4.2)], 0)
    o = m.get(a)
    assert o is not None
    (b,) = m.update([ObjectObservation("chair", 0.8, _slab(3.9, 1), _feat(), 2.0)], 1)
    assert b == a and o.contact_range_m == 2.0
    assert abs(float(o.points[:, 0].mean()) - 3.9) < 0.01
    # seen again from farther: the nearer estimate stays
    (c,) = m.update([ObjectObservation("chair", 0.8, _slab(4.1, 2), _feat(), 4.0)], 2)
    assert c == a and o.contact_range_m == 2.0
    assert abs(float(o.points[:, 0].mean()) - 3.9) < 0.01


def test_the_arrival_check_goes_by_the_latest_foot_seen_ahead() -> None:
    """Regression: arrived by the map, the robot looked down at its target and stopped when
    that object's own foot was not in the picture, a step or two short (3 of the 5 stops a
    step short in 80 rgb episodes): the look down missed it (a bed seen 1.65 m off two
    steps before), or saw it where the map did not put it, so that it went to a new object
    (a sofa, a bed). The foot is the latest seen ahead, of the target or of its label."""
    c = GroundContactConfig(enabled=True)

    def at(step: int, oid: int, label: str, x: float, y: float) -> SeenFoot:
        return SeenFoot(oid, label, (x, y), step)

    def ahead(feet: list[SeenFoot]) -> float | None:
        f = foot_ahead(feet, 0.0, 0.0, 0.0, 2, "bed", c)  # at the origin facing +x
        return None if f is None else math.hypot(*f.xy_m)

    assert ahead([]) is None
    # seen two steps ago, not in the latest picture: its distance from here
    assert ahead([at(15, 2, "bed", 1.2, 0.1)]) == pytest.approx(math.hypot(1.2, 0.1))
    # the latest picture wins; the same label counts as the target
    assert ahead([at(15, 2, "bed", 1.2, 0.0), at(17, 9, "bed", 1.4, 0.0)]) == pytest.approx(1.4)
    # in one picture the target's own foot is preferred, then the nearest
    assert ahead([at(17, 9, "bed", 1.0, 0.0), at(17, 2, "bed", 1.3, 0.0)]) == pytest.approx(1.3)
    assert ahead([at(17, 9, "bed", 1.6, 0.0), at(17, 8, "bed", 1.1, 0.0)]) == pytest.approx(1.1)
    # other labels, feet behind or beside the robot, and far ones are not the target's
    assert ahead([at(17, 5, "chair", 1.0, 0.0)]) is None
    assert ahead([at(17, 2, "bed", -1.0, 0.0), at(17, 2, "bed", 1.0, 1.5)]) is None
    assert ahead([at(17, 2, "bed", c.max_range_m + 0.5, 0.0)]) is None


def test_the_arrival_check_counts_the_targets_foot_at_the_edge_of_the_picture() -> None:
    """Regression (rgb, scene 7 ep 3): 0.75 m from a 2.45 m wide sofa, facing its centre,
    the look down saw its nearest foot 0.79 m off at 36 degrees, just outside the 35 degrees
    then allowed; the foot seen a step before, 1.56 m off straight ahead, sent the robot 3
    steps on, to 0.25 m from the sofa (0.75 m of path the episode did not need). The
    target's own foot counts out to the picture's edge."""
    c = GroundContactConfig(enabled=True)
    yaw = math.radians(-66.0)
    near = (0.79 * math.cos(yaw + math.radians(36.0)), 0.79 * math.sin(yaw + math.radians(36.0)))
    far = (1.56 * math.cos(yaw), 1.56 * math.sin(yaw))
    feet = [SeenFoot(1, "sofa", far, 22), SeenFoot(1, "sofa", near, 23)]
    assert foot_ahead(feet, 0.0, 0.0, yaw, 1, "sofa", c) is feet[1]
    # beside the robot (out of the picture) it is still not the target's
    side = (0.79 * math.cos(yaw + math.radians(60.0)), 0.79 * math.sin(yaw + math.radians(60.0)))
    assert foot_ahead([SeenFoot(1, "sofa", side, 23)], 0.0, 0.0, yaw, 1, "sofa", c) is None
    # another detection with its label that far aside is not (scene 0 ep 3: a second "tv
    # monitor" at the picture's edge sent the robot, already in range, after it)
    assert foot_ahead([SeenFoot(7, "sofa", near, 23)], 0.0, 0.0, yaw, 1, "sofa", c) is None
