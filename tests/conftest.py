"""Shared small, seeded fixtures."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest

from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.scene import Scene
from ranger.presets import Preset

# numba probes TBB first and warns that this machine's is too old; it then uses OpenMP
warnings.filterwarnings("ignore", message=".*TBB threading layer.*")


@pytest.fixture(scope="session")
def small_scene() -> Scene:
    return generate_scene(SceneConfig(seed=1, num_rooms=4))


@pytest.fixture(scope="session")
def small_world(small_scene: Scene) -> SimWorld:
    return SimWorld(small_scene, SimConfig(camera=CameraConfig(160, 120)))


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Tiny random GroundingDINO, OWLv2, SAM and CLIP folders (save_pretrained), built here."""
    from ranger.perception.models.random_init import save_all

    return save_all(tmp_path_factory.mktemp("models"))


@pytest.fixture(scope="session")
def tiny_preset(tiny_models: dict[str, Path]) -> Callable[[Preset], Preset]:
    """Turns a model preset into one pointed at the tiny folders (offline, CPU, every box
    kept: random weights score low)."""
    return lambda preset: _tiny_preset(preset, tiny_models)


def _tiny_preset(preset: Preset, models: dict[str, Path]) -> Preset:
    from ranger.perception.models.config import ModelPerceptionConfig
    from ranger.perception.models.loading import DeviceChoice, RuntimeConfig

    assert isinstance(preset.perception, ModelPerceptionConfig)
    p = preset.perception.with_models(
        str(models["grounding_dino"]),
        str(models["sam"]),
        str(models["clip"]),
        RuntimeConfig(device=DeviceChoice.CPU, offline=True),
    )
    return replace(preset, perception=replace(p, detector=replace(p.detector, box_threshold=0.0)))
