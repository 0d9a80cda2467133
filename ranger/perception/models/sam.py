"""SAM-family masks prompted by boxes through transformers (SlimSAM, SAM ViT-B, ...).

The image is encoded once per frame; every box is a prompt to the mask decoder, which
returns one low-resolution mask per box that the processor upsamples to the frame's size
(undoing its resize and padding). The mask is clipped to its box.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ranger.envs.base import Frame
from ranger.geometry.base import PointMap
from ranger.perception.base import Detection, pixel_box
from ranger.perception.models.config import SegmenterConfig
from ranger.perception.models.loading import RuntimeConfig, load_with_processor


class SamSegmenter:
    """Segmenter protocol over SamModel (default SlimSAM-uniform-77)."""

    def __init__(self, config: SegmenterConfig, runtime: RuntimeConfig) -> None:
        from transformers import SamModel, SamProcessor

        self.config = config
        self._processor, self._model, self._device, self._dtype = load_with_processor(
            SamModel, SamProcessor, config.model, runtime
        )

    def segment(
        self, frame: Frame, detections: Sequence[Detection], point_map: PointMap | None = None
    ) -> list[np.ndarray]:
        if not detections:
            return []
        boxes = [[list(d.box_xyxy) for d in detections]]
        inputs = self._processor(images=frame.rgb, input_boxes=boxes, return_tensors="pt")
        pixel_values = inputs["pixel_values"].to(self._device, self._dtype)
        with torch.no_grad():
            emb = self._model.get_image_embeddings(pixel_values)
            res = self._model(
                image_embeddings=emb,
                input_boxes=inputs["input_boxes"].to(self._device, self._dtype),
                multimask_output=False,
            )
        masks = self._processor.image_processor.post_process_masks(
            res.pred_masks.float().cpu(), inputs["original_sizes"], inputs["reshaped_input_sizes"]
        )[0]  # (boxes, 1, H, W) bool
        out = []
        for d, m in zip(detections, masks, strict=True):
            x0, y0, x1, y1 = pixel_box(d.box_xyxy, frame.width, frame.height)
            clip = np.zeros((frame.height, frame.width), dtype=bool)
            clip[y0:y1, x0:x1] = True
            out.append(m[0].numpy().astype(bool) & clip)
        return out
