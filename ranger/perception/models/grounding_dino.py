"""GroundingDINO open-vocabulary boxes through transformers.

The text prompt is the queries joined as "q1. q2. q3."; every query owns the tokens that
fall inside its characters, and a box's score for a query is its best token probability.
Boxes come out normalised to the image (centre, size) and are scaled to the frame's pixels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ranger.envs.base import Frame
from ranger.perception.models.boxes import cxcywh_to_xyxy
from ranger.perception.models.zero_shot import ZeroShotDetector


def build_prompt(queries: Sequence[str]) -> tuple[str, list[tuple[int, int]]]:
    """The GroundingDINO prompt of the queries and each query's character span in it."""
    spans, parts, pos = [], [], 0
    for q in queries:
        t = " ".join(q.lower().split())
        spans.append((pos, pos + len(t)))
        parts.append(t)
        pos += len(t) + 2  # ". "
    return ". ".join(parts) + ".", spans


def token_query_matrix(
    offsets: Sequence[tuple[int, int]], spans: Sequence[tuple[int, int]], max_len: int
) -> np.ndarray:
    """(Q, max_len) 0/1: token t belongs to query q (special tokens, offset (0, 0), to none)."""
    m = np.zeros((len(spans), max_len), dtype=np.float32)
    for t, (a, b) in enumerate(offsets[:max_len]):
        if b <= a:
            continue
        for q, (s0, s1) in enumerate(spans):
            if a >= s0 and b <= s1:
                m[q, t] = 1.0
    return m


class GroundingDinoDetector(ZeroShotDetector):
    """Detector protocol over GroundingDinoForObjectDetection (default grounding-dino-tiny)."""

    def _score_boxes(
        self, frames: Sequence[Frame], queries: Sequence[str]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        prompt, spans = build_prompt(queries)
        tok = self._processor.tokenizer(prompt, return_offsets_mapping=True)
        max_len = int(self._model.config.max_text_len)
        if len(tok["input_ids"]) > max_len:
            raise ValueError(
                f"the detector prompt has {len(tok['input_ids'])} tokens, the model takes {max_len}; use fewer or shorter queries"
            )
        owner = torch.from_numpy(token_query_matrix(tok["offset_mapping"], spans, max_len))
        res = self._model(
            **self._inputs(images=[f.rgb for f in frames], text=[prompt] * len(frames))
        )
        probs = res.logits.float().sigmoid().cpu()  # (B, boxes, max_len)
        L = probs.shape[-1]
        # a query's score: its best token
        per_query = (probs[..., None, :L] * owner[None, None, :, :L]).amax(-1)
        boxes = res.pred_boxes.float().cpu().numpy()
        return [
            (cxcywh_to_xyxy(b, f.width, f.height), pq.numpy())
            for f, pq, b in zip(frames, per_query, boxes, strict=True)
        ]
