"""Box conversions and filtering shared by the open-vocabulary detectors."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ranger.perception.base import Detection


def cxcywh_to_xyxy(boxes: np.ndarray, scale_x: float, scale_y: float) -> np.ndarray:
    """(N, 4) normalised centre-size boxes -> pixel corner boxes (x0, y0, x1, y1)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    cx, cy, w, h = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        [
            (cx - w / 2) * scale_x,
            (cy - h / 2) * scale_y,
            (cx + w / 2) * scale_x,
            (cy + h / 2) * scale_y,
        ],
        axis=1,
    )


def select_detections(
    boxes_xyxy: np.ndarray,
    query_scores: np.ndarray,
    queries: Sequence[str],
    width: int,
    height: int,
    threshold: float,
    nms_iou: float,
    max_detections: int,
) -> list[Detection]:
    """Detections from per-box, per-query scores (N, Q): each box takes its best query,
    boxes under the threshold go, boxes are clipped to the image, and per label only the
    best of boxes overlapping by more than nms_iou stays; at most max_detections, best first."""
    if len(boxes_xyxy) == 0 or not queries:
        return []
    best_q = np.argmax(query_scores, axis=1)
    best_s = query_scores[np.arange(len(best_q)), best_q]
    b = np.clip(boxes_xyxy, 0, [width, height, width, height])
    ok = (best_s >= threshold) & (b[:, 2] - b[:, 0] >= 1) & (b[:, 3] - b[:, 1] >= 1)
    out: list[Detection] = []
    for q in np.unique(best_q[ok]):
        idx = np.nonzero(ok & (best_q == q))[0]
        xywh = [[float(x0), float(y0), float(x1 - x0), float(y1 - y0)] for x0, y0, x1, y1 in b[idx]]
        keep = cv2.dnn.NMSBoxes(xywh, [float(s) for s in best_s[idx]], threshold, nms_iou)
        for k in np.asarray(keep, dtype=np.int64).reshape(-1):
            i = idx[k]
            x0, y0, x1, y1 = (float(v) for v in b[i])
            out.append(Detection((x0, y0, x1, y1), queries[int(q)], float(best_s[i])))
    out.sort(key=lambda d: -d.score)
    return out[:max_detections]
