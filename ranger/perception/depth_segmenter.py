"""A weight-free segmenter: the dominant depth layer inside each box.

A detector's box holds the object and whatever lies behind it. With the frame's point map
the object is the depth layer around the median depth of the box's central part; pixels
farther or nearer than depth_tolerance_m (+15% of that depth, since depth noise grows with
distance) are background. Without a point map the whole box is returned.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ranger.envs.base import Frame
from ranger.geometry.base import CONFIDENCE_THRESHOLD, PointMap
from ranger.perception.base import Detection, pixel_box


class DepthClusterSegmenter:
    """Box -> mask from the keyframe's depth (see the module docstring)."""

    def __init__(self, depth_tolerance_m: float = 0.3) -> None:
        if depth_tolerance_m <= 0:
            raise ValueError(f"depth_tolerance_m must be > 0, got {depth_tolerance_m}")
        self.depth_tolerance_m = depth_tolerance_m

    def segment(
        self, frame: Frame, detections: Sequence[Detection], point_map: PointMap | None = None
    ) -> list[np.ndarray]:
        """Masks at the frame's size. The point map covers the camera image, which may be
        larger than the frame (a keyframe kept at reduced size): boxes are scaled to it."""
        H, W = frame.height, frame.width
        out = []
        for d in detections:
            x0, y0, x1, y1 = pixel_box(d.box_xyxy, W, H)
            m = np.zeros((H, W), dtype=bool)
            if x1 <= x0 or y1 <= y0:
                out.append(m)
                continue
            if point_map is None:
                m[y0:y1, x0:x1] = True
                out.append(m)
                continue
            h, w = point_map.confidence.shape
            CH, CW = h * point_map.stride, w * point_map.stride  # camera pixels it covers
            if (CH, CW) == (H, W):
                out.append(self._layer(point_map, (x0, y0, x1, y1), H, W))
                continue
            sx, sy = CW / W, CH / H
            big = self._layer(
                point_map,
                (int(x0 * sx), int(y0 * sy), int(np.ceil(x1 * sx)), int(np.ceil(y1 * sy))),
                CH,
                CW,
            )
            small = cv2.resize(big.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
            out.append(small.astype(bool))
        return out

    def _layer(self, pm: PointMap, box: tuple[int, int, int, int], H: int, W: int) -> np.ndarray:
        s = pm.stride
        h, w = pm.confidence.shape
        x0, y0, x1, y1 = box
        # point-map cells whose pixel centres (s * i + s // 2) fall inside the box
        r0, r1 = max(0, (y0 - s // 2 + s - 1) // s), min(h, (y1 - 1 - s // 2) // s + 1)
        c0, c1 = max(0, (x0 - s // 2 + s - 1) // s), min(w, (x1 - 1 - s // 2) // s + 1)
        m = np.zeros((H, W), dtype=bool)
        if r1 <= r0 or c1 <= c0:
            return m
        z = pm.points_cam[r0:r1, c0:c1, 2]
        ok = (pm.confidence[r0:r1, c0:c1] >= CONFIDENCE_THRESHOLD) & (z > 0)
        if not ok.any():
            return m
        hh, ww = z.shape
        centre = np.zeros_like(ok)
        centre[hh // 4 : hh - hh // 4 or hh, ww // 4 : ww - ww // 4 or ww] = True
        ref = z[ok & centre] if (ok & centre).any() else z[ok]
        z0 = float(np.median(ref))
        keep = ok & (np.abs(z - z0) <= self.depth_tolerance_m + 0.15 * z0)
        # every cell stands for the s x s pixels around its centre
        up = np.repeat(np.repeat(keep, s, axis=0), s, axis=1)
        py0, px0 = r0 * s, c0 * s
        py1, px1 = min(H, py0 + up.shape[0]), min(W, px0 + up.shape[1])
        m[py0:py1, px0:px1] = up[: py1 - py0, : px1 - px0]
        clip = np.zeros_like(m)
        clip[y0:y1, x0:x1] = True
        return m & clip
