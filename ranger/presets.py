"""Named configurations (presets) and the factory that assembles a navigator from one.

- ``privileged``: the simulator's true depth and pose (L3MVN-style RGB + depth + pose) with
  RANGER's full hierarchical planner; perception from the simulator's semantic sensor.
- ``privileged-nearest-frontier``: the same with nearest-frontier exploration (ablation of
  the high-level planner).
- ``random``: a random walk that calls stop at random (the floor).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from types import MappingProxyType

from ranger.envs.sim.categories import DISTRACTOR_CATEGORIES, OBJECTNAV_CATEGORIES
from ranger.envs.sim.env import SimEnv
from ranger.geometry.privileged import PrivilegedGeometry, PrivilegedGeometryConfig
from ranger.navigator import Navigator, NavigatorConfig, NavigatorSettings
from ranger.perception.sim_sensor import (
    SimDetectorNoise,
    SimEmbedder,
    SimMaskSegmenter,
    SimSemanticDetector,
)
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.planning.high_level import FrontierChoice, PlannerConfig


class GeometryKind(StrEnum):
    PRIVILEGED = "privileged"


class PerceptionKind(StrEnum):
    SIM = "sim"


@dataclass(frozen=True)
class Preset:
    """A named, complete configuration."""

    name: str
    description: str
    geometry: GeometryKind = GeometryKind.PRIVILEGED
    perception: PerceptionKind = PerceptionKind.SIM
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    geometry_config: PrivilegedGeometryConfig = field(default_factory=PrivilegedGeometryConfig)
    detector_noise: SimDetectorNoise = field(default_factory=SimDetectorNoise)


VOCABULARY: tuple[str, ...] = OBJECTNAV_CATEGORIES + tuple(
    c for c in DISTRACTOR_CATEGORIES if c not in ("door", "window")
)

_BASE = NavigatorConfig(settings=NavigatorSettings(vocabulary=VOCABULARY))

PRESETS: Mapping[str, Preset] = MappingProxyType(
    {
        "privileged": Preset(
            "privileged", "true depth + pose, full hierarchical planner", navigator=_BASE
        ),
        "privileged-nearest-frontier": Preset(
            "privileged-nearest-frontier",
            "true depth + pose, nearest-frontier exploration (planner ablation)",
            navigator=replace(_BASE, planner=PlannerConfig(frontier_choice=FrontierChoice.NEAREST)),
        ),
        "random": Preset(
            "random",
            "random walk with random stops (floor)",
            navigator=replace(_BASE, settings=replace(_BASE.settings, random_policy=True)),
        ),
    }
)


def get_preset(name: str) -> Preset:
    """The preset called name; unknown names raise ValueError listing the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None


def build_sim_navigator(
    preset: Preset, env: SimEnv, text: MiniLMTextEncoder, seed: int = 0
) -> Navigator:
    """Assemble a navigator for the built-in simulator from a preset."""
    geometry = PrivilegedGeometry(env.privileged, env.intrinsics, preset.geometry_config)
    detector = SimSemanticDetector(env.privileged, text, preset.detector_noise, seed=seed)
    segmenter = SimMaskSegmenter(env.privileged)
    embedder = SimEmbedder(env.privileged, text)
    cfg = replace(preset.navigator, settings=replace(preset.navigator.settings, seed=seed))
    return Navigator(env, geometry, detector, segmenter, embedder, cfg)
