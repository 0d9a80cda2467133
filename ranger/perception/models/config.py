"""Typed configuration of the model perception (detector, segmenter, embedder) and its
named presets. ``setup()`` loads every model before anything is wired, so a missing one
fails with one ModelNotAvailableError and leaves nothing half-built."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from types import MappingProxyType

from ranger.perception.base import Perception
from ranger.perception.models.loading import RuntimeConfig


class DetectorKind(StrEnum):
    GROUNDING_DINO = "grounding-dino"
    OWLV2 = "owlv2"


class SegmenterKind(StrEnum):
    SAM = "sam"  # SAM-family masks prompted by the boxes
    DEPTH_CLUSTER = "depth-cluster"  # no weights: the box's dominant depth layer


@dataclass(frozen=True)
class DetectorConfig:
    """Open-vocabulary detector: model id or folder, the score a box's best query needs
    (for GroundingDINO a query's score is the best of its tokens), NMS IoU per label and a
    cap per image."""

    kind: DetectorKind = DetectorKind.GROUNDING_DINO
    model: str = "IDEA-Research/grounding-dino-tiny"
    box_threshold: float = 0.35
    nms_iou: float = 0.6
    max_detections: int = 20


@dataclass(frozen=True)
class SegmenterConfig:
    """Masks from boxes: a SAM-family model (SlimSAM-77 by default: SAM ViT-B costs about
    12 s per image on this CPU) or the weight-free depth-cluster segmenter, whose
    depth_tolerance_m is the half-width of the depth layer kept (plus 15% of its depth)."""

    kind: SegmenterKind = SegmenterKind.SAM
    model: str = "Zigeng/SlimSAM-uniform-77"
    depth_tolerance_m: float = 0.3


@dataclass(frozen=True)
class EmbedderConfig:
    """CLIP: model id or folder, the text prompt template, and the padding around a mask's
    box (fraction of its size) when the region is cropped for embedding."""

    model: str = "openai/clip-vit-base-patch32"
    prompt_template: str = "a photo of a {}."
    crop_padding_frac: float = 0.15
    min_crop_px: int = 8


@dataclass(frozen=True)
class ModelPerceptionConfig:
    """GroundingDINO (or OWLv2) + a SAM-family segmenter + CLIP through transformers."""

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig)
    embedder: EmbedderConfig = field(default_factory=EmbedderConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)

    def with_models(
        self,
        detector: str | None = None,
        segmenter: str | None = None,
        embedder: str | None = None,
        runtime: RuntimeConfig | None = None,
    ) -> ModelPerceptionConfig:
        """A copy with other model ids or folders (None keeps the current one)."""
        return replace(
            self,
            detector=replace(self.detector, model=detector or self.detector.model),
            segmenter=replace(self.segmenter, model=segmenter or self.segmenter.model),
            embedder=replace(self.embedder, model=embedder or self.embedder.model),
            runtime=runtime or self.runtime,
        )

    def model_refs(self) -> list[str]:
        """Every model id or folder this configuration loads."""
        refs = [self.detector.model, self.embedder.model]
        if self.segmenter.kind == SegmenterKind.SAM:
            refs.append(self.segmenter.model)
        return refs

    def setup(self) -> Perception:
        """Load the models (raises ModelNotAvailableError naming the first missing one)."""
        # imported here: transformers' model modules are heavy and only this path needs them
        from ranger.perception.depth_segmenter import DepthClusterSegmenter
        from ranger.perception.models.clip import ClipEmbedder
        from ranger.perception.models.grounding_dino import GroundingDinoDetector
        from ranger.perception.models.owlv2 import Owlv2Detector
        from ranger.perception.models.sam import SamSegmenter

        embedder = ClipEmbedder(self.embedder, self.runtime)
        detector = (
            GroundingDinoDetector(self.detector, self.runtime)
            if self.detector.kind == DetectorKind.GROUNDING_DINO
            else Owlv2Detector(self.detector, self.runtime)
        )
        segmenter = (
            SamSegmenter(self.segmenter, self.runtime)
            if self.segmenter.kind == SegmenterKind.SAM
            else DepthClusterSegmenter(self.segmenter.depth_tolerance_m)
        )
        return Perception(detector, segmenter, embedder)


#: named model perception configurations
MODEL_PERCEPTION_PRESETS: Mapping[str, ModelPerceptionConfig] = MappingProxyType(
    {
        # the paper's stack with the lighter SAM
        "paper": ModelPerceptionConfig(),
        # the same with the weight-free depth-cluster masks (fastest on a CPU)
        "paper-depth-masks": ModelPerceptionConfig(
            segmenter=SegmenterConfig(kind=SegmenterKind.DEPTH_CLUSTER)
        ),
        # the detector ablation: OWLv2 instead of GroundingDINO
        "owlv2": ModelPerceptionConfig(
            detector=DetectorConfig(
                kind=DetectorKind.OWLV2,
                model="google/owlv2-base-patch16-ensemble",
                box_threshold=0.2,
            )
        ),
    }
)
