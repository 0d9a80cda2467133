"""OWLv2 open-vocabulary boxes through transformers (the detector ablation).

OWLv2 pads every image to a square (bottom and right) before resizing, so its normalised
boxes are fractions of the padded side: both axes scale by max(width, height).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from ranger.envs.base import Frame
from ranger.perception.base import Detection
from ranger.perception.models.boxes import cxcywh_to_xyxy, select_detections
from ranger.perception.models.config import DetectorConfig
from ranger.perception.models.loading import RuntimeConfig, load_model, load_pretrained


class Owlv2Detector:
    """Detector protocol over Owlv2ForObjectDetection."""

    def __init__(self, config: DetectorConfig, runtime: RuntimeConfig) -> None:
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        self.config = config
        self.runtime = runtime
        self._processor = load_pretrained(AutoProcessor, config.model, runtime)
        self._model = load_model(AutoModelForZeroShotObjectDetection, config.model, runtime)
        self._device = runtime.torch_device()
        self._dtype = runtime.torch_dtype()
        self._max_text = int(self._model.config.text_config.max_position_embeddings)

    def detect(self, frame: Frame, queries: Sequence[str]) -> list[Detection]:
        return self.detect_many([frame], queries)[0]

    def detect_many(self, frames: Sequence[Frame], queries: Sequence[str]) -> list[list[Detection]]:
        """Detections for several frames, runtime.batch_size images per forward pass."""
        if not queries:
            return [[] for _ in frames]
        texts = [" ".join(q.lower().split()) for q in queries]
        out: list[list[Detection]] = []
        bs = max(1, self.runtime.batch_size)
        for i in range(0, len(frames), bs):
            chunk = frames[i : i + bs]
            inputs = self._processor(
                text=[texts] * len(chunk),
                images=[f.rgb for f in chunk],
                padding=True,
                truncation=True,
                max_length=self._max_text,
                return_tensors="pt",
            ).to(self._device)
            inputs["pixel_values"] = inputs["pixel_values"].to(self._dtype)
            with torch.no_grad():
                res = self._model(**inputs)
            scores = res.logits.float().sigmoid().cpu()  # (B, patches, Q)
            for f, sc, boxes in zip(chunk, scores, res.pred_boxes.float().cpu(), strict=True):
                side = float(max(f.width, f.height))
                xyxy = cxcywh_to_xyxy(boxes.numpy(), side, side)
                out.append(
                    select_detections(
                        xyxy,
                        sc.numpy(),
                        queries,
                        f.width,
                        f.height,
                        self.config.box_threshold,
                        self.config.nms_iou,
                        self.config.max_detections,
                    )
                )
        return out
