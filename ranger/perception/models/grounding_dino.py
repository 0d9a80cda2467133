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
from ranger.perception.base import Detection
from ranger.perception.models.boxes import cxcywh_to_xyxy, select_detections
from ranger.perception.models.config import DetectorConfig
from ranger.perception.models.loading import RuntimeConfig, load_model, load_pretrained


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


class GroundingDinoDetector:
    """Detector protocol over GroundingDinoForObjectDetection (default grounding-dino-tiny)."""

    def __init__(self, config: DetectorConfig, runtime: RuntimeConfig) -> None:
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        self.config = config
        self.runtime = runtime
        self._processor = load_pretrained(AutoProcessor, config.model, runtime)
        self._model = load_model(AutoModelForZeroShotObjectDetection, config.model, runtime)
        self._device = runtime.torch_device()
        self._dtype = runtime.torch_dtype()

    def detect(self, frame: Frame, queries: Sequence[str]) -> list[Detection]:
        return self.detect_many([frame], queries)[0]

    def detect_many(self, frames: Sequence[Frame], queries: Sequence[str]) -> list[list[Detection]]:
        """Detections for several frames, runtime.batch_size images per forward pass."""
        if not queries:
            return [[] for _ in frames]
        prompt, spans = build_prompt(queries)
        tok = self._processor.tokenizer(prompt, return_offsets_mapping=True)
        max_len = int(self._model.config.max_text_len)
        if len(tok["input_ids"]) > max_len:
            raise ValueError(
                f"the detector prompt has {len(tok['input_ids'])} tokens, the model takes {max_len}; use fewer or shorter queries"
            )
        owner = torch.from_numpy(token_query_matrix(tok["offset_mapping"], spans, max_len))
        out: list[list[Detection]] = []
        bs = max(1, self.runtime.batch_size)
        for i in range(0, len(frames), bs):
            chunk = frames[i : i + bs]
            inputs = self._processor(
                images=[f.rgb for f in chunk], text=[prompt] * len(chunk), return_tensors="pt"
            ).to(self._device)
            inputs["pixel_values"] = inputs["pixel_values"].to(self._dtype)
            with torch.no_grad():
                res = self._model(**inputs)
            probs = res.logits.float().sigmoid().cpu()  # (B, boxes, max_len)
            L = probs.shape[-1]
            # a query's score: its best token
            per_query = (probs[..., None, :L] * owner[None, None, :, :L]).amax(-1)
            for f, pq, boxes in zip(chunk, per_query, res.pred_boxes.float().cpu(), strict=True):
                xyxy = cxcywh_to_xyxy(boxes.numpy(), f.width, f.height)
                out.append(
                    select_detections(
                        xyxy,
                        pq.numpy(),
                        queries,
                        f.width,
                        f.height,
                        self.config.box_threshold,
                        self.config.nms_iou,
                        self.config.max_detections,
                    )
                )
        return out
