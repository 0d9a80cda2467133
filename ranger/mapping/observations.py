"""Detections lifted to object observations: masks, region embeddings, world points.

A detection's points come from the frame's point map where its depth is trusted; with the
floor's height known and the ground-contact prior on, one with too little trusted depth, or
whose depth contradicts where it is seen standing on the floor, is stood on the floor
instead (mapping/ground_contact.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Frame
from ranger.geometry.base import CONFIDENCE_THRESHOLD, PointMap
from ranger.mapping.ground_contact import (
    GroundContactConfig,
    depth_contradicts_contact,
    find_floor_contact,
    floor_below,
    stand_on_floor,
)
from ranger.mapping.object_map import ObjectObservation
from ranger.perception.base import Detection, Embedder, Segmenter


def mask_on_grid(mask: np.ndarray, point_map: PointMap, camera: CameraIntrinsics) -> np.ndarray:
    """A pixel mask (at camera resolution or a scaled copy of it) sampled at the pixel
    centres of the point map's cells: (h, w) bool."""
    s = point_map.stride
    h, w = point_map.confidence.shape
    rows = ((np.arange(h) * s + s // 2) * mask.shape[0] // camera.height).clip(0, mask.shape[0] - 1)
    cols = ((np.arange(w) * s + s // 2) * mask.shape[1] // camera.width).clip(0, mask.shape[1] - 1)
    return mask[np.ix_(rows, cols)]


class DetectionLifter:
    """Turns a frame's detections into object observations through the segmenter and the
    embedder. contact: the ground-contact prior; mask_depth_band: keep only a detection's
    points within this fraction (at least 0.25 m) of its median depth (None keeps all: exact
    depth; window-matched depth bleeds across object edges)."""

    def __init__(
        self,
        segmenter: Segmenter,
        embedder: Embedder,
        intrinsics: CameraIntrinsics,
        contact: GroundContactConfig,
        mask_depth_band: float | None = None,
    ) -> None:
        self.segmenter = segmenter
        self.embedder = embedder
        self.intrinsics = intrinsics
        self.contact = contact
        self.mask_depth_band = mask_depth_band

    def lift(
        self,
        frame: Frame,
        dets: Sequence[Detection],
        point_map: PointMap | None,
        T_world_cam: np.ndarray,
        floor_z_m: float | None = None,
        floor_px: np.ndarray | None = None,
    ) -> list[ObjectObservation]:
        """Masks and region embeddings of dets, lifted to world points through point_map
        (frame may be smaller than the camera image: masks are resampled); floor_z_m: the
        floor's height (None: no floor stand-ins); floor_px: the frame's floor mask (a
        contact counts only where the floor is seen just below the mask, for the depth
        check, for the foot kept with the observation and for the placement by a far
        contact, GroundContactConfig.place_beyond_m)."""
        contact = self.contact
        floor = floor_z_m if contact.enabled else None
        if not dets or (point_map is None and floor is None):
            return []
        masks = self.segmenter.segment(frame, dets, point_map)
        feats = self.embedder.embed_regions(frame, masks)
        band = self.mask_depth_band
        if point_map is not None:
            z = point_map.points_cam[..., 2]
            trusted = point_map.confidence >= CONFIDENCE_THRESHOLD
        obs = []
        for d, m, f in zip(dets, masks, feats, strict=True):
            # where it touches the floor: the placement when depth has too little, and kept
            # with the observation for the arrival check where the floor is seen below it
            foot = (
                None
                if floor is None
                else find_floor_contact(m, self.intrinsics, T_world_cam, floor, contact)
            )
            foot_xy = None
            if foot is not None and (floor_px is None or floor_below(m, floor_px, contact)):
                foot_xy = foot.xy_m
            if point_map is not None:
                ms = mask_on_grid(m, point_map, self.intrinsics) & trusted
                if band is not None and ms.sum() >= 3:
                    # window-matched depth bleeds across object edges: keep the object's layer
                    med = float(np.median(z[ms]))
                    ms &= np.abs(z - med) <= max(0.25, band * med)
                # far off, a contact seen on the floor places it better than depth does
                far = (
                    contact.place_beyond_m is not None
                    and floor_px is not None
                    and foot_xy is not None
                    and foot is not None
                    and foot.range_m > contact.place_beyond_m
                )
                if (
                    ms.sum() >= 3
                    and not far
                    and not (
                        foot is not None
                        and depth_contradicts_contact(
                            float(np.median(z[ms])), foot, m, floor_px, contact
                        )
                    )
                ):
                    pts = point_map.world_points(T_world_cam, ms)
                    cam = T_world_cam[:2, 3]
                    rng = float(np.median(np.hypot(pts[:, 0] - cam[0], pts[:, 1] - cam[1])))
                    obs.append(
                        ObjectObservation(d.label, d.score, pts, f, None, foot_xy, view_range_m=rng)
                    )
                    continue
            if foot is None or floor is None:
                continue
            stride = point_map.stride if point_map is not None else contact.stride_px
            slab = stand_on_floor(m, foot, stride, self.intrinsics, T_world_cam, floor)
            if slab is not None:
                obs.append(ObjectObservation(d.label, d.score, slab, f, foot.range_m, foot_xy))
        return obs
