"""Detections lifted to object observations (ranger/mapping/observations.py)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ranger.camera import CameraIntrinsics, T_world_cam_from_agent
from ranger.envs.base import Frame
from ranger.geometry.base import PointMap
from ranger.mapping.ground_contact import GroundContactConfig
from ranger.mapping.observations import DetectionLifter
from ranger.perception.base import Detection

_CAM = CameraIntrinsics.from_hfov(64, 48, 90.0)  # f = 32 px
_HEIGHT_M = 0.88


class _BoxSegmenter:
    def segment(
        self, frame: Frame, detections: Sequence[Detection], point_map: PointMap | None = None
    ) -> list[np.ndarray]:
        masks = []
        for d in detections:
            m = np.zeros((frame.height, frame.width), dtype=bool)
            x0, y0, x1, y1 = (int(v) for v in d.box_xyxy)
            m[y0:y1, x0:x1] = True
            masks.append(m)
        return masks


class _UnitEmbedder:
    dim = 4

    def embed_texts(self, texts: Sequence[str]) -> np.ndarray:
        return np.tile(np.eye(4, dtype=np.float32)[0], (len(texts), 1))

    def embed_frame(self, frame: Frame) -> np.ndarray:
        return np.eye(4, dtype=np.float32)[0]

    def embed_regions(self, frame: Frame, masks: Sequence[np.ndarray]) -> np.ndarray:
        return np.tile(np.eye(4, dtype=np.float32)[1], (len(masks), 1))

    def embed_strips(self, frame: Frame, n: int) -> np.ndarray:
        return np.zeros((n, 4), dtype=np.float32)


def _point_map(depth_m: np.ndarray, confidence: float) -> PointMap:
    """Stride-1 point map of a per-pixel depth image."""
    v, u = np.mgrid[0 : _CAM.height, 0 : _CAM.width].astype(np.float32) + 0.5
    pts = np.stack(
        [(u - _CAM.cx) / _CAM.fx * depth_m, (v - _CAM.cy) / _CAM.fy * depth_m, depth_m], axis=-1
    )
    return PointMap(pts.astype(np.float32), np.full(depth_m.shape, confidence, np.float32), 1)


def _lifter(contact: bool, band: float | None) -> DetectionLifter:
    cfg = GroundContactConfig(enabled=contact)
    return DetectionLifter(_BoxSegmenter(), _UnitEmbedder(), _CAM, cfg, band)


_FRAME = Frame(np.zeros((48, 64, 3), dtype=np.uint8), 0.0, 0)
_T = T_world_cam_from_agent(0.0, 0.0, 0.0, 0.0, _HEIGHT_M)
# a box whose lower edge (row 38) meets the floor 0.88 / (14 / 32) = 2.0 m ahead
_CHAIR = Detection((28.0, 20.0, 36.0, 38.0), "chair", 0.8)


def test_depth_that_bled_in_front_of_an_object_is_cut_by_the_band() -> None:
    depth = np.full((48, 64), 2.0, dtype=np.float32)
    depth[20:24, 28:36] = 1.0  # a strip of the box matched something a meter nearer
    pm = _point_map(depth, confidence=5.0)
    (kept,) = _lifter(contact=False, band=0.2).lift(_FRAME, [_CHAIR], pm, _T)
    (raw,) = _lifter(contact=False, band=None).lift(_FRAME, [_CHAIR], pm, _T)
    ahead = kept.points_world[:, 0]  # the camera looks along +x
    assert len(kept.points_world) == 8 * 14 and np.allclose(ahead, 2.0, atol=1e-4)
    assert len(raw.points_world) == 8 * 18 and ahead.min() > raw.points_world[:, 0].min() + 0.9
    assert kept.contact_range_m is None and kept.label == "chair"
    # the view's range (horizontal, meters), for the object map's far-view rule
    assert kept.view_range_m is not None and abs(kept.view_range_m - 2.0) < 0.05


def test_without_trusted_depth_an_object_stands_on_the_floor() -> None:
    pm = _point_map(np.full((48, 64), 2.0, dtype=np.float32), confidence=0.0)
    (obs,) = _lifter(contact=True, band=0.2).lift(_FRAME, [_CHAIR], pm, _T, floor_z_m=0.0)
    assert obs.contact_range_m is not None and abs(obs.contact_range_m - 2.0) < 0.05
    assert obs.foot_xy_m is not None and abs(obs.foot_xy_m[0] - 2.0) < 0.05
    assert np.allclose(obs.points_world[:, 0], obs.points_world[0, 0], atol=0.05)  # a vertical slab
    # without the contact prior, an object with no trusted depth is not placed at all
    assert _lifter(contact=False, band=0.2).lift(_FRAME, [_CHAIR], pm, _T, floor_z_m=0.0) == []


def test_a_foot_is_kept_only_where_the_floor_is_seen_below_the_mask() -> None:
    """Regression (seed-2-ctx0-001): the lowest pixel of a tv monitor on a stand is no floor
    contact; its ray met the floor 4 m off, behind the monitor, and the robot, 0.4 m from
    the monitor, stepped toward that foot and into the stand. Only a mask with the floor
    seen below it keeps a foot (its depth placement is unchanged)."""
    pm = _point_map(np.full((48, 64), 2.0, dtype=np.float32), confidence=5.0)
    floor = np.zeros((48, 64), dtype=bool)
    floor[38:, :] = True
    stand = floor.copy()
    stand[38:, 30:34] = False  # something under the box's middle ...
    under = floor.copy()
    under[38:, 26:38] = False  # ... and under all of it
    lift = _lifter(contact=True, band=0.2).lift
    for floor_px, kept in ((floor, True), (stand, True), (under, False), (None, True)):
        (obs,) = lift(_FRAME, [_CHAIR], pm, _T, floor_z_m=0.0, floor_px=floor_px)
        assert (obs.foot_xy_m is not None) == kept
        assert obs.contact_range_m is None and np.allclose(obs.points_world[:, 0], 2.0, atol=1e-4)


def test_a_contact_seen_far_off_places_the_object_instead_of_depth() -> None:
    """Far off, monocular depth misplaces objects more than their floor contact does
    (GroundContactConfig.place_beyond_m): beyond that range a mask with floor below it is
    placed by its contact, nearer by depth, and without floor seen below by depth."""
    depth = np.full((48, 64), 3.0, dtype=np.float32)  # depth puts the chair 1 m too far
    pm = _point_map(depth, confidence=5.0)
    floor = np.zeros((48, 64), dtype=bool)
    floor[38:, :] = True

    def lift(beyond: float | None, floor_px: np.ndarray | None) -> np.ndarray:
        cfg = GroundContactConfig(enabled=True, place_beyond_m=beyond)
        (obs,) = DetectionLifter(_BoxSegmenter(), _UnitEmbedder(), _CAM, cfg, 0.2).lift(
            _FRAME, [_CHAIR], pm, _T, floor_z_m=0.0, floor_px=floor_px
        )
        assert (obs.contact_range_m is not None) == (beyond == 1.5 and floor_px is not None)
        return obs.points_world[:, 0]

    assert np.allclose(lift(1.5, floor), 2.0, atol=0.05)  # the contact, 2 m ahead
    assert np.allclose(lift(2.5, floor), 3.0, atol=1e-4)  # nearer than 2.5 m: depth
    assert np.allclose(lift(None, floor), 3.0, atol=1e-4)
    assert np.allclose(lift(1.5, None), 3.0, atol=1e-4)  # no floor seen: no contact to trust
