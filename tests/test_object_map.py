"""Association and fusion of detections into objects."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.geometry.base import PointMap
from ranger.mapping.object_map import (
    MappedObject,
    ObjectMap,
    ObjectMapConfig,
    ObjectObservation,
    geometric_overlap,
    objects_in_view,
    objects_under_boxes,
    voxel_downsample,
)
from ranger.perception.base import Detection
from ranger.presets import get_preset


def _box_points(
    lo: tuple[float, float, float], hi: tuple[float, float, float], n: int = 400, seed: int = 0
) -> np.ndarray:
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


def _feat(i: int, dim: int = 8) -> np.ndarray:
    v = np.zeros(dim, dtype=np.float32)
    v[i] = 1.0
    return v


def test_partial_views_of_one_object_merge() -> None:
    m = ObjectMap()
    front = _box_points((0, 0, 0), (1.0, 0.3, 0.5))
    side = _box_points((0.6, 0, 0), (1.0, 1.0, 0.5), seed=1)
    ids = m.update([ObjectObservation("bed", 0.6, front, _feat(0))], step=0)
    ids += m.update([ObjectObservation("bed", 0.9, side, _feat(0))], step=1)
    assert ids == [0, 0] and len(m) == 1
    o = m.get(0)
    assert o is not None
    assert o.confidence == 0.9 and o.n_detections == 2
    lo, hi = o.bbox
    assert np.allclose(lo[:2], [0, 0], atol=0.05) and np.allclose(hi[:2], [1.0, 1.0], atol=0.05)


def test_monocular_views_of_one_object_placed_apart_merge() -> None:
    """Regression: monocular depth put two views of one bed 0.3 m apart (disjoint clouds,
    boxes touching); at 0.1 m overlap voxels they stayed two objects, and the first, in view
    while the detections went to the second, failed verification. The RGB presets use 0.25 m
    voxels; two chairs 1 m apart stay two."""
    near = _box_points((0, 0, 0.3), (1.0, 0.3, 0.6))
    far = _box_points((0, 0.6, 0.3), (1.0, 0.9, 0.6), seed=1)
    other = _box_points((0, 1.9, 0.3), (1.0, 2.2, 0.6), seed=2)
    voxel = get_preset("rgb").navigator.objects.overlap_voxel_m
    assert voxel == 0.25
    for v, n in ((0.1, 2), (voxel, 1)):
        m = ObjectMap(ObjectMapConfig(overlap_voxel_m=v))
        m.update([ObjectObservation("bed", 0.9, near, _feat(0))], 0)
        m.update([ObjectObservation("bed", 0.9, far, _feat(0))], 1)
        assert len(m) == n
    m.update([ObjectObservation("bed", 0.9, other, _feat(0))], 2)
    assert len(m) == 2


def test_same_label_far_apart_stays_separate_and_labels_fuse_by_count() -> None:
    m = ObjectMap()
    a = _box_points((0, 0, 0), (0.5, 0.5, 0.9))
    b = _box_points((2, 0, 0), (2.5, 0.5, 0.9))
    m.update(
        [
            ObjectObservation("chair", 0.8, a, _feat(0)),
            ObjectObservation("chair", 0.8, b, _feat(0)),
        ],
        0,
    )
    assert len(m) == 2
    # the detector calls the first chair a sofa: the feature comes from the pixels (a view
    # with some background, cosine 0.9), so it merges; the majority label wins, the feature
    # moves by its count weight
    view = np.zeros(8, dtype=np.float32)
    view[:2] = (0.9, np.sqrt(1 - 0.81))
    m.update([ObjectObservation("sofa", 0.5, a, view)], 1)
    m.update([ObjectObservation("chair", 0.7, a, _feat(0))], 2)
    o = m.get(0)
    assert o is not None and o.label == "chair" and o.n_detections == 3
    assert np.isclose(np.linalg.norm(o.feature), 1.0)
    assert o.feature[0] > o.feature[1] > 0
    # an unrelated feature (cosine 0) on the same points does not merge
    m.update([ObjectObservation("lamp", 0.5, a, _feat(2))], 3)
    assert len(m) == 3


def test_neighbours_with_touching_clouds_stay_apart() -> None:
    """Regression: a nightstand against a bed (MiniLM cosine 0.60, clouds touching: overlap
    near 1 at the RGB presets' 0.25 m overlap voxels) scored 0.8 and merged; the fused
    feature then matched "nightstand" as often as "bed", and the robot, standing at the bed,
    dropped it as the goal and explored for 60 steps. Features less alike than min_visual
    never associate."""
    cfg = get_preset("rgb").navigator.objects
    m = ObjectMap(cfg)
    bed = _box_points((0, 0, 0), (2.0, 1.6, 0.5))
    stand = _box_points((1.95, 0, 0), (2.35, 0.4, 0.55), 100, seed=1)
    assert geometric_overlap(stand, bed, m.config.overlap_voxel_m) > 0.5
    f_stand = np.zeros(8, dtype=np.float32)
    f_stand[:2] = (0.6, 0.8)
    assert float(f_stand @ _feat(0)) < m.config.min_visual
    ids = m.update([ObjectObservation("bed", 0.9, bed, _feat(0))], 0)
    ids += m.update([ObjectObservation("nightstand", 0.9, stand, f_stand)], 1)
    assert ids == [0, 1]
    bed_obj = m.get(0)
    assert bed_obj is not None and np.allclose(bed_obj.feature, _feat(0))
    # with the gate off, the overlap alone merges them (what the default used to do)
    loose = ObjectMap(replace(cfg, min_visual=-1.0))
    loose.update([ObjectObservation("bed", 0.9, bed, _feat(0))], 0)
    assert loose.update([ObjectObservation("nightstand", 0.9, stand, f_stand)], 1) == [0]


def test_different_labels_without_overlap_make_new_objects() -> None:
    m = ObjectMap(ObjectMapConfig(tau=0.55))
    a = _box_points((0, 0, 0), (0.5, 0.5, 0.5))
    near = _box_points((0.7, 0, 0), (1.2, 0.5, 0.5))
    m.update([ObjectObservation("toilet", 0.9, a, _feat(0))], 0)
    m.update([ObjectObservation("sink", 0.9, near, _feat(1))], 1)
    assert len(m) == 2


def test_geometric_overlap_and_downsampling() -> None:
    a = _box_points((0, 0, 0), (1, 1, 1), 2000)
    assert geometric_overlap(a, a, 0.1) == 1.0
    assert geometric_overlap(a, a + 5.0, 0.1) == 0.0
    part = a[a[:, 0] < 0.3]
    assert geometric_overlap(part, a, 0.1) == 1.0
    d = voxel_downsample(a, 0.25)
    assert len(d) <= 64 and len(d) > 40


def test_tiny_observations_are_ignored() -> None:
    m = ObjectMap(ObjectMapConfig(min_points=8))
    assert m.update([ObjectObservation("plant", 0.9, np.zeros((3, 3)), _feat(0))], 0) == [-1]
    assert len(m) == 0


def _wall_view(depth_m: float) -> tuple[PointMap, CameraIntrinsics]:
    """A frontal plane at depth_m filling a 64 x 48 camera (camera frame: z forward)."""
    intr = CameraIntrinsics.from_hfov(64, 48, 90.0)
    v, u = np.mgrid[0:48, 0:64].astype(np.float32)
    z = np.full((48, 64), depth_m, np.float32)
    pts = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], -1)
    return PointMap(pts, np.full((48, 64), 5.0, np.float32), 1), intr


def test_objects_behind_a_wall_are_not_in_view() -> None:
    """Regression: an object 0.9 m away behind a wall 0.5 m away counted as in view (the
    test compared the wall with the object's centre less its size), so an object only a video
    showed was rejected for not being detected through the wall."""
    pm, intr = _wall_view(0.5)
    T_world_cam = np.eye(4)

    def obj(oid: int, z0: float, size: float) -> MappedObject:
        g = np.linspace(-size / 2, size / 2, 5)
        pts = np.array([[x, y, z0 + d] for x in g for y in g for d in (0.0, size)])
        return MappedObject(oid, pts, np.array([1.0, 0.0]), 0.9, Counter({"plant": 1}))

    behind = obj(0, 0.9, 0.4)  # nearest point 0.9 m, centre 1.1 m: hidden by the wall
    on_wall = obj(1, 0.35, 0.1)  # in front of the wall
    assert objects_in_view([behind, on_wall], pm, T_world_cam, intr) == {1}
    # no wall in the way (far background): both in view
    far, _ = _wall_view(3.0)
    assert objects_in_view([behind, on_wall], far, T_world_cam, intr) == {0, 1}


def test_where_depth_is_unsure_the_map_decides_what_hides_an_object() -> None:
    """Regression (seed-105-0-000, `rgb`): monocular depth is confident on a few percent of
    the pixels, so the depth test above rarely ran; a true goal seen round a wall counted
    as in view and missed in every frame, and was rejected as a false positive. Where the
    pixel's depth is not confident, hidden_in_map decides, from the object's nearest
    point; where it is, the depth does."""
    pm, intr = _wall_view(0.5)
    unsure = PointMap(pm.points_cam, np.zeros_like(pm.confidence), pm.stride)
    T_world_cam = np.eye(4)
    g = np.linspace(-0.2, 0.2, 5)
    pts = np.array([[x, y, 0.9 + d] for x in g for y in g for d in (0.0, 0.4)])
    behind = MappedObject(0, pts, np.array([1.0, 0.0]), 0.9, Counter({"plant": 1}))
    asked: list[np.ndarray] = []

    def wall_between(xy: np.ndarray) -> bool:
        asked.append(xy)
        return True

    assert objects_in_view([behind], unsure, T_world_cam, intr) == {0}
    assert objects_in_view([behind], unsure, T_world_cam, intr, hidden_in_map=wall_between) == set()
    assert len(asked) == 1 and asked[0].shape == (2,)
    near = pts[np.isclose(pts[:, 2], 0.9)][:, :2]
    assert np.min(np.linalg.norm(near - asked[0], axis=1)) < 1e-9  # its nearest face
    assert objects_in_view([behind], unsure, T_world_cam, intr, hidden_in_map=lambda xy: False) == {
        0
    }
    far, _ = _wall_view(3.0)  # confident depth, nothing in front: the map is not asked
    assert objects_in_view([behind], far, T_world_cam, intr, hidden_in_map=wall_between) == {0}
    assert len(asked) == 1


def _slab(oid: int, x0: float, x1: float, z_m: float, label: str = "bed") -> MappedObject:
    """A frontal slab of points from x0 to x1 (camera frame) at depth z_m, 0.4 m tall."""
    pts = np.array([[x, y, z_m] for x in np.linspace(x0, x1, 21) for y in (-0.2, 0.0, 0.2)])
    return MappedObject(oid, pts, np.array([1.0, 0.0]), 0.9, Counter({label: 1}))


def test_an_object_cut_off_by_the_frame_is_not_in_view() -> None:
    """Regression: a bed seen from beside it (centre in the image, most of it outside) was
    counted as in view; the detector missed it there, and the misses rejected the true goal
    on arrival. The camera sees x in [-1, 1] m at 1 m depth (90 degrees)."""
    pm, intr = _wall_view(3.0)
    whole = _slab(0, -0.6, 0.6, 1.0)  # inside the frame
    cut = _slab(1, -0.5, 4.5, 1.0)  # centre at x = 2 m: outside the central 80% anyway
    wide = _slab(2, -2.5, 2.5, 1.0)  # centre in the middle, 60% of it outside
    assert objects_in_view([whole, cut, wide], pm, np.eye(4), intr) == {0}
    # a looser threshold lets the wide one count
    assert objects_in_view([whole, wide], pm, np.eye(4), intr, min_inside=0.3) == {0, 2}


def test_an_object_small_in_view_is_not_in_view() -> None:
    """Regression: a bed across the room (under 2,000 pixels of a 640x480 view) was missed
    by the detector four frames in a row, as detectors miss what is small, and the misses
    rejected it as a false positive while the robot walked up to it. Objects whose points
    span less than min_area_frac of the image are not counted as in view."""
    pm, intr = _wall_view(3.0)
    near = _slab(0, -0.3, 0.3, 1.0)  # 0.6 x 0.4 m at 1 m: 30% x 40% of the image
    far = _slab(1, -0.3, 0.3, 2.5)  # the same at 2.5 m: about 1.3% of it
    tiny = _slab(2, -0.1, 0.1, 2.5)  # a third as wide: 0.4%
    assert objects_in_view([near, far, tiny], pm, np.eye(4), intr) == {0, 1}
    assert objects_in_view([near, far, tiny], pm, np.eye(4), intr, min_area_frac=0.0) == {
        0,
        1,
        2,
    }


def test_a_box_of_the_objects_label_vouches_for_it() -> None:
    """Regression: a detection whose points went to another fragment of the same bed (or to
    none, too little trusted depth) counted as a miss of every other bed in view."""
    intr = CameraIntrinsics.from_hfov(64, 48, 90.0)
    left = _slab(0, -0.6, -0.2, 1.0)  # projects round u = 13
    right = _slab(1, 0.2, 0.6, 1.0)  # round u = 51
    chair = _slab(2, -0.6, -0.2, 1.0, label="chair")
    objs = [left, right, chair]
    box = [Detection((0.0, 10.0, 30.0, 40.0), "bed", 0.8)]  # over the left one only
    assert objects_under_boxes(objs, {0, 1, 2}, box, np.eye(4), intr, (64, 48)) == {0}
    # only candidates count; the chair under the box has another label
    assert objects_under_boxes(objs, {1, 2}, box, np.eye(4), intr, (64, 48)) == set()
    # boxes in pixels of a frame twice the intrinsics' size
    big = [Detection((0.0, 20.0, 60.0, 80.0), "bed", 0.8)]
    assert objects_under_boxes(objs, {0, 1}, big, np.eye(4), intr, (128, 96)) == {0}
    # an object behind the camera is under no box
    back = _slab(3, -0.6, -0.2, -1.0)
    assert objects_under_boxes([back], {3}, box, np.eye(4), intr, (64, 48)) == set()


def test_boxes_vouch_for_an_object_only_so_long() -> None:
    """Regression (seed-100-0-004, `rgb`): monocular depth put one view of a sofa 3 m in
    front of it; the boxes of the real sofa behind it vouched for the stray copy in every
    frame as the robot walked up, no miss was counted, and the robot stopped at it. A box
    vouches for at most max_vouched_run frames since a detection was last fused in."""
    m = ObjectMap(ObjectMapConfig(max_vouched_run=3))
    (oid,) = m.update(
        [ObjectObservation("sofa", 0.9, _box_points((1, 0, 0), (1.5, 0.5, 0.5)), _feat(0))], 0
    )
    o = m.get(oid)
    assert o is not None
    for _ in range(5):
        m.note_visibility({oid}, set(), {oid})
    assert (o.n_in_view, o.n_missed, o.n_vouched_run) == (5, 2, 3)
    # a detection fused in starts the count again
    m.note_visibility({oid}, {oid}, set())
    m.note_visibility({oid}, set(), {oid})
    assert (o.n_in_view, o.n_missed, o.n_vouched_run) == (7, 2, 1)
    # without a limit, boxes vouch for it for good; in view and under no box is a miss
    free = ObjectMap(ObjectMapConfig(max_vouched_run=None))
    (fid,) = free.update(
        [ObjectObservation("sofa", 0.9, _box_points((1, 0, 0), (1.5, 0.5, 0.5)), _feat(0))], 0
    )
    for _ in range(6):
        free.note_visibility({fid}, set(), {fid})
    free.note_visibility({fid}, set())
    f = free.get(fid)
    assert f is not None and (f.n_in_view, f.n_missed) == (7, 1)


def test_a_far_depth_view_gives_way_to_nearer_views() -> None:
    """Regression (seed-103-0-003, `rgb`): a sofa first seen by depth from 4.6 m got points
    that plane-sweep depth bled onto the coffee table in front of it, and kept them through
    every nearer view; 0.6 m from those, the robot stopped beside the table, 1.4 m from the
    sofa. Depth views farther than provisional_beyond_m stand in, as ground-contact
    stand-ins do, until a nearer view replaces them; near views still add up."""
    far_m = get_preset("rgb").navigator.objects.provisional_beyond_m
    assert far_m == 2.5 and get_preset("privileged").navigator.objects.provisional_beyond_m is None
    sofa = _box_points((0, 0, 0.3), (2.0, 0.9, 0.8))
    bled = np.vstack([sofa, _box_points((0.5, -1.0, 0.3), (1.5, -0.4, 0.45), n=80, seed=1)])
    seat = _box_points((0, 0, 0.3), (1.0, 0.9, 0.5), seed=2)

    def obs(points: np.ndarray, range_m: float, contact: bool = False) -> ObjectObservation:
        if contact:
            return ObjectObservation("sofa", 0.9, points, _feat(0), contact_range_m=range_m)
        return ObjectObservation("sofa", 0.9, points, _feat(0), view_range_m=range_m)

    m = ObjectMap(ObjectMapConfig(provisional_beyond_m=far_m))
    (a,) = m.update([obs(bled, 4.6)], 0)
    o = m.get(a)
    assert o is not None and o.view_range_m == 4.6 and o.contact_range_m is None
    assert m.update([obs(bled, 5.0)], 1) == [a] and o.view_range_m == 4.6  # farther: kept
    # a nearer stand-in replaces the far depth view, which then cannot replace it back
    assert m.update([obs(sofa, 3.0, contact=True)], 2) == [a]
    assert o.contact_range_m == 3.0 and o.view_range_m == 3.0 and o.points[:, 1].min() > -0.01
    assert m.update([obs(bled, 4.0)], 3) == [a] and o.points[:, 1].min() > -0.01
    # near depth replaces any stand-in, and from then on near views add up, far ones not
    assert m.update([obs(sofa, 1.8)], 4) == [a] and o.view_range_m is None
    assert o.contact_range_m is None
    assert m.update([obs(bled, 4.0)], 5) == [a] and o.points[:, 1].min() > -0.01
    assert m.update([obs(seat + np.array([0.0, 0.0, 0.5]), 1.5)], 6) == [a]
    assert o.n_detections == 7 and o.points[:, 2].max() > 0.95
    # without the setting (true depth) every depth view adds up, at any range
    m = ObjectMap()
    m.update([obs(bled, 4.6)], 0)
    (o,) = m
    m.update([obs(sofa, 1.8)], 1)
    assert o.view_range_m is None and o.points[:, 1].min() < -0.35
