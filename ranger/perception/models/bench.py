"""Perception benchmark: time each real-size architecture per keyframe at 640x480, and the
whole keyframe pipeline (detect -> masks -> region + view embeddings).

Weights are random (built by random_init at the published sizes), which is fine for timing
and nothing else. The frame is a rendered simulator view; the device is chosen automatically
(cuda when present).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ranger.envs.base import Frame
from ranger.geometry.base import PointMap
from ranger.perception.base import Detection
from ranger.perception.models.config import (
    DetectorConfig,
    DetectorKind,
    EmbedderConfig,
    ModelPerceptionConfig,
    SegmenterConfig,
    SegmenterKind,
)
from ranger.perception.models.loading import RuntimeConfig
from ranger.perception.models.random_init import (
    ModelSize,
    save_clip,
    save_grounding_dino,
    save_owlv2,
    save_sam,
)

QUERIES = ("toilet", "chair", "sofa", "bed", "tv monitor", "plant", "table", "sink")


@dataclass(frozen=True)
class PerceptionTiming:
    """Median and spread (ms) of one stage over the repeats."""

    stage: str
    model: str
    ms_median: float
    ms_min: float
    ms_max: float
    note: str = ""


def _time(fn: Callable[[], object], repeats: int) -> tuple[float, float, float]:
    fn()  # warm-up: first calls allocate and pick kernels
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts), min(ts), max(ts)


def sim_keyframe(width: int = 640, height: int = 480, seed: int = 0) -> tuple[Frame, PointMap]:
    """A rendered simulator view and its true point map (the depth-cluster masks need one)."""
    from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
    from ranger.envs.sim.env import SimEnv, SimWorld
    from ranger.envs.sim.generator import generate_scene
    from ranger.geometry.privileged import PrivilegedGeometry

    world = SimWorld(
        generate_scene(SceneConfig(seed=seed)), SimConfig(camera=CameraConfig(width, height))
    )
    env = SimEnv(world, seed=seed)
    env.reset()
    frame = env.observe()
    assert env.intrinsics is not None
    geo = PrivilegedGeometry(env.privileged, env.intrinsics).track(frame, None)
    assert geo.point_map is not None
    return frame, geo.point_map


def run_perception_bench(
    repeats: int = 3,
    regions: int = 8,
    include_sam_vit_b: bool = True,
    include_owlv2: bool = True,
    model_dir: Path | None = None,
    runtime: RuntimeConfig | None = None,
) -> list[PerceptionTiming]:
    """Build, load and time the architectures; regions: boxes segmented and embedded per
    keyframe (a typical indoor view yields 5-10)."""
    rt = runtime or RuntimeConfig()
    frame, pm = sim_keyframe()
    W, H = frame.width, frame.height
    rng = np.random.default_rng(0)
    boxes = []
    for i in range(regions):
        w, h = rng.uniform(60, 220), rng.uniform(60, 200)
        x, y = rng.uniform(0, W - w), rng.uniform(0, H - h)
        boxes.append(Detection((x, y, x + w, y + h), QUERIES[i % len(QUERIES)], 0.5))
    out: list[PerceptionTiming] = []
    dev = rt.torch_device().type
    with tempfile.TemporaryDirectory() as tmp:
        root = model_dir or Path(tmp)
        folders = {
            "grounding-dino-tiny": save_grounding_dino(root / "gdino", ModelSize.FULL),
            "slimsam-77": save_sam(root / "slimsam", ModelSize.FULL),
            "clip-vit-b-32": save_clip(root / "clip", ModelSize.FULL),
        }
        if include_owlv2:
            folders["owlv2-base-16"] = save_owlv2(root / "owlv2", ModelSize.FULL)
        if include_sam_vit_b:
            folders["sam-vit-b"] = save_sam(root / "sam_b", ModelSize.FULL, vit_b=True)
        base = ModelPerceptionConfig(
            detector=DetectorConfig(model=str(folders["grounding-dino-tiny"]), box_threshold=0.0),
            segmenter=SegmenterConfig(model=str(folders["slimsam-77"])),
            embedder=EmbedderConfig(model=str(folders["clip-vit-b-32"])),
            runtime=rt,
        )
        p = base.setup()
        q = list(QUERIES)
        note = f"{dev}, random weights, 640x480"

        def add(stage: str, model: str, fn: Callable[[], object], extra: str = "") -> None:
            med, lo, hi = _time(fn, repeats)
            out.append(PerceptionTiming(stage, model, med, lo, hi, (note + extra)))

        add(
            "detect",
            "grounding-dino-tiny",
            lambda: p.detector.detect(frame, q),
            f", {len(q)} queries",
        )
        add(
            "segment", "slimsam-77", lambda: p.segmenter.segment(frame, boxes), f", {regions} boxes"
        )
        add("embed view", "clip-vit-b-32", lambda: p.embedder.embed_frame(frame))
        masks = p.segmenter.segment(frame, boxes)
        add(
            "embed regions",
            "clip-vit-b-32",
            lambda: p.embedder.embed_regions(frame, masks),
            f", {regions} crops",
        )
        depth = replace(base, segmenter=SegmenterConfig(kind=SegmenterKind.DEPTH_CLUSTER)).setup()
        add(
            "segment",
            "depth-cluster",
            lambda: depth.segmenter.segment(frame, boxes, pm),
            f", {regions} boxes",
        )

        def keyframe() -> None:
            dets = p.detector.detect(frame, q)[:regions] or boxes
            ms = p.segmenter.segment(frame, dets, pm)
            p.embedder.embed_regions(frame, ms)
            p.embedder.embed_frame(frame)

        add("keyframe pipeline", "gdino + slimsam + clip", keyframe, f", {regions} regions")
        if include_owlv2:
            owl = replace(
                base,
                detector=DetectorConfig(
                    kind=DetectorKind.OWLV2, model=str(folders["owlv2-base-16"]), box_threshold=0.0
                ),
            ).setup()
            add(
                "detect",
                "owlv2-base-16",
                lambda: owl.detector.detect(frame, q),
                f", {len(q)} queries",
            )
        if include_sam_vit_b:
            vb = replace(base, segmenter=SegmenterConfig(model=str(folders["sam-vit-b"]))).setup()
            add(
                "segment",
                "sam-vit-b",
                lambda: vb.segmenter.segment(frame, boxes),
                f", {regions} boxes",
            )
    return out


def format_perception_table(rows: list[PerceptionTiming]) -> str:
    head = f"{'stage':<18} {'model':<24} {'ms p50':>9} {'ms min':>9} {'ms max':>9}  note"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r.stage:<18} {r.model:<24} {r.ms_median:>9.1f} {r.ms_min:>9.1f} {r.ms_max:>9.1f}  {r.note}"
        )
    return "\n".join(lines)
