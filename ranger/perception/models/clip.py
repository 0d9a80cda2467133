"""CLIP embeddings through transformers: goal texts, whole keyframes and region crops.

Texts go through a prompt template ("a photo of a {}."). A region is cropped around its
mask's bounding box with padding (context helps CLIP; the paper crops with padding) and
padded to a square with grey so the processor's centre crop cuts nothing off.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Sequence

import numpy as np
import torch

from ranger.envs.base import Frame
from ranger.perception.base import TextEmbeddingCache, normalize, strip_edges
from ranger.perception.models.config import EmbedderConfig
from ranger.perception.models.loading import RuntimeConfig, load_with_processor


def crop_box(
    mask: np.ndarray, padding_frac: float, min_px: int
) -> tuple[int, int, int, int] | None:
    """Pixel crop (x0, y0, x1, y1) around a mask's bounding box, padded by padding_frac of
    its size on each side, clipped to the image; None for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    H, W = mask.shape
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    py = max(int(round(padding_frac * (y1 - y0))), (min_px - (y1 - y0) + 1) // 2, 0)
    px = max(int(round(padding_frac * (x1 - x0))), (min_px - (x1 - x0) + 1) // 2, 0)
    return max(0, x0 - px), max(0, y0 - py), min(W, x1 + px), min(H, y1 + py)


def pad_square(img: np.ndarray, value: int = 124) -> np.ndarray:
    """The image centred on a square canvas of its longer side."""
    h, w = img.shape[:2]
    s = max(h, w)
    out = np.full((s, s, 3), value, dtype=np.uint8)
    y, x = (s - h) // 2, (s - w) // 2
    out[y : y + h, x : x + w] = img
    return out


class ClipEmbedder:
    """Embedder protocol over CLIPModel; text embeddings are cached per text."""

    def __init__(self, config: EmbedderConfig, runtime: RuntimeConfig) -> None:
        from transformers import CLIPModel, CLIPProcessor

        self.config = config
        self.runtime = runtime
        self._processor, self._model, self._device, self._dtype = load_with_processor(
            CLIPModel, CLIPProcessor, config.model, runtime
        )
        self._cache = TextEmbeddingCache(self.dim)
        self._lock = threading.Lock()

    @property
    def dim(self) -> int:
        return int(self._model.config.projection_dim)

    def embed_texts(self, texts: Sequence[str]) -> np.ndarray:
        with self._lock:
            return self._cache.embed(texts, self._embed_texts)

    def _embed_texts(self, texts: list[str]) -> np.ndarray:
        prompts = [self.config.prompt_template.format(t) for t in texts]
        tok = self._processor.tokenizer(
            prompts, padding=True, truncation=True, return_tensors="pt"
        ).to(self._device)
        with torch.no_grad():
            feats = self._model.get_text_features(**tok).pooler_output
        return normalize(feats.float().cpu().numpy()).astype(np.float32)

    def _embed_images(self, images: Sequence[np.ndarray]) -> np.ndarray:
        out = []
        bs = max(1, self.runtime.batch_size)
        for i in range(0, len(images), bs):
            px = self._processor.image_processor(
                images=list(images[i : i + bs]), return_tensors="pt"
            )
            pv = px["pixel_values"].to(self._device, self._dtype)
            with torch.no_grad():
                feats = self._model.get_image_features(pixel_values=pv).pooler_output
            out.append(normalize(feats.float().cpu().numpy()).astype(np.float32))
        return np.concatenate(out) if out else np.zeros((0, self.dim), dtype=np.float32)

    def embed_frame(self, frame: Frame) -> np.ndarray:
        return self._embed_images([pad_square(frame.rgb)])[0]

    def embed_strips(self, frame: Frame, n: int) -> np.ndarray:
        w = frame.rgb.shape[1]
        edges = strip_edges(w, n)
        return self._embed_images(
            [pad_square(frame.rgb[:, a:b]) for a, b in itertools.pairwise(edges)]
        )

    def embed_regions(self, frame: Frame, masks: Sequence[np.ndarray]) -> np.ndarray:
        crops, where = [], []
        for i, m in enumerate(masks):
            b = crop_box(m, self.config.crop_padding_frac, self.config.min_crop_px)
            if b is None:
                continue
            x0, y0, x1, y1 = b
            crops.append(pad_square(frame.rgb[y0:y1, x0:x1]))
            where.append(i)
        out = np.zeros((len(masks), self.dim), dtype=np.float32)
        if crops:
            out[where] = self._embed_images(crops)
        return out
