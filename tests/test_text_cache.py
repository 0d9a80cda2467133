"""The bounded text-embedding cache the embedders share (ranger/perception/base.py)."""

from __future__ import annotations

import numpy as np

from ranger.perception.base import TextEmbeddingCache


def test_the_cache_embeds_each_text_once_and_stays_bounded() -> None:
    calls: list[list[str]] = []

    def compute(texts: list[str]) -> np.ndarray:
        calls.append(texts)
        return np.array([[float(len(t)), 1.0] for t in texts], dtype=np.float32)

    cache = TextEmbeddingCache(dim=2, max_texts=3)
    out = cache.embed(["bed", "toilet", "bed"], compute)
    assert calls == [["bed", "toilet"]]  # a repeated text is embedded once
    assert out.shape == (3, 2) and out.dtype == np.float32 and out[0, 0] == out[2, 0] == 3.0
    cache.embed(["bed", "sofa"], compute)
    assert calls[-1] == ["sofa"] and len(cache) == 3
    # a fourth text evicts the least recently used one (toilet), not the one just used
    cache.embed(["tv"], compute)
    assert len(cache) == 3
    cache.embed(["bed", "toilet"], compute)
    assert calls[-1] == ["toilet"]
    # more texts in one call than the cache holds still all come back
    many = [f"thing {i}" for i in range(10)]
    assert cache.embed(many, compute)[:, 0].tolist() == [float(len(t)) for t in many]
    assert len(cache) == 3
    assert cache.embed([], compute).shape == (0, 2)
