"""The part every open-vocabulary box detector shares: loading, batching, box selection."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from ranger.envs.base import Frame
from ranger.perception.base import Detection
from ranger.perception.models.boxes import select_detections
from ranger.perception.models.config import DetectorConfig
from ranger.perception.models.loading import RuntimeConfig, load_with_processor


class ZeroShotDetector(ABC):
    """Detector protocol over a transformers zero-shot detection model. Subclasses turn one
    batch of frames into per-frame pixel boxes (N, 4) and per-query scores (N, Q)."""

    def __init__(self, config: DetectorConfig, runtime: RuntimeConfig) -> None:
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        self.config = config
        self.runtime = runtime
        self._processor, self._model, self._device, self._dtype = load_with_processor(
            AutoModelForZeroShotObjectDetection, AutoProcessor, config.model, runtime
        )

    def detect(self, frame: Frame, queries: Sequence[str]) -> list[Detection]:
        return self.detect_many([frame], queries)[0]

    def detect_many(self, frames: Sequence[Frame], queries: Sequence[str]) -> list[list[Detection]]:
        """Detections for several frames, runtime.batch_size images per forward pass."""
        if not queries:
            return [[] for _ in frames]
        out: list[list[Detection]] = []
        bs = max(1, self.runtime.batch_size)
        for i in range(0, len(frames), bs):
            chunk = frames[i : i + bs]
            with torch.no_grad():
                scored = self._score_boxes(chunk, queries)
            for f, (xyxy, scores) in zip(chunk, scored, strict=True):
                c = self.config
                out.append(
                    select_detections(
                        xyxy,
                        scores,
                        queries,
                        f.width,
                        f.height,
                        c.box_threshold,
                        c.nms_iou,
                        c.max_detections,
                    )
                )
        return out

    def _inputs(self, **kw: Any) -> Any:
        """Processor outputs on the model's device, pixels in the model's dtype."""
        inputs = self._processor(return_tensors="pt", **kw).to(self._device)
        inputs["pixel_values"] = inputs["pixel_values"].to(self._dtype)
        return inputs

    @abstractmethod
    def _score_boxes(
        self, frames: Sequence[Frame], queries: Sequence[str]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per frame: pixel boxes (N, 4) and their scores for each query (N, Q)."""
