"""Shared small, seeded fixtures."""

from __future__ import annotations

import warnings

import pytest

from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.scene import Scene

# numba probes TBB first and warns that this machine's is too old; it then uses OpenMP
warnings.filterwarnings("ignore", message=".*TBB threading layer.*")


@pytest.fixture(scope="session")
def small_scene() -> Scene:
    return generate_scene(SceneConfig(seed=1, num_rooms=4))


@pytest.fixture(scope="session")
def small_world(small_scene: Scene) -> SimWorld:
    return SimWorld(small_scene, SimConfig(camera=CameraConfig(160, 120)))
