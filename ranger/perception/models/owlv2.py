"""OWLv2 open-vocabulary boxes through transformers (the detector ablation).

OWLv2 pads every image to a square (bottom and right) before resizing, so its normalised
boxes are fractions of the padded side: both axes scale by max(width, height).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ranger.envs.base import Frame
from ranger.perception.models.boxes import cxcywh_to_xyxy
from ranger.perception.models.zero_shot import ZeroShotDetector


class Owlv2Detector(ZeroShotDetector):
    """Detector protocol over Owlv2ForObjectDetection."""

    def _score_boxes(
        self, frames: Sequence[Frame], queries: Sequence[str]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        texts = [" ".join(q.lower().split()) for q in queries]
        res = self._model(
            **self._inputs(
                text=[texts] * len(frames),
                images=[f.rgb for f in frames],
                padding=True,
                truncation=True,
                max_length=int(self._model.config.text_config.max_position_embeddings),
            )
        )
        scores = res.logits.float().sigmoid().cpu().numpy()  # (B, patches, Q)
        boxes = res.pred_boxes.float().cpu().numpy()
        out = []
        for f, sc, b in zip(frames, scores, boxes, strict=True):
            side = float(max(f.width, f.height))
            out.append((cxcywh_to_xyxy(b, side, side), sc))
        return out
