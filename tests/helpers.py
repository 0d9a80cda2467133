"""Hand-built scenes for tests."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.materials import BASE_MATERIALS
from ranger.envs.sim.scene import Scene, SceneObject, vec3
from ranger.envs.sim.views import look_at_object
from ranger.presets import Preset
from server.settings import ServerSettings


def box_room_scene(size: tuple[float, float, float] = (4.0, 3.0, 2.5)) -> Scene:
    """A closed box room [0, sx] x [0, sy] x [0, sz] built from inward-facing quads; each of the
    six faces is its own instance (0 floor, 1 ceiling, 2 wall x=0, 3 wall x=sx, 4 y=0, 5 y=sy)."""
    sx, sy, sz = size
    corners = np.array(
        [[x, y, z] for z in (0, sz) for y in (0, sy) for x in (0, sx)], dtype=np.float64
    )
    quads = {
        "floor": (0, 1, 3, 2),
        "ceiling": (4, 6, 7, 5),
        "x0": (0, 2, 6, 4),
        "x1": (1, 5, 7, 3),
        "y0": (0, 4, 5, 1),
        "y1": (2, 3, 7, 6),
    }
    tris, inst = [], []
    for k, (a, b, c, d) in enumerate(quads.values()):
        tris += [[a, b, c], [a, c, d]]
        inst += [k, k]
    cats = ["floor", "ceiling", "wall", "wall", "wall", "wall"]
    objects = []
    for k, cat in enumerate(cats):
        pts = corners[list(quads.values())[k], :]
        objects.append(
            SceneObject(k, cat, -1, vec3(pts.min(0)), vec3(pts.max(0)), ((2 * k, 2 * k + 2),))
        )
    return Scene(
        corners,
        np.asarray(tris, dtype=np.int32),
        np.zeros(len(tris), dtype=np.int16),
        np.asarray(inst, dtype=np.int32),
        BASE_MATERIALS,
        tuple(objects),
        (),
        (),
        "box-room",
    )


def easy_start(world: SimWorld, category: str) -> AgentState:
    """In the object's room, 1.3-3.2 m away, facing away from it (the look-around finds it)."""
    obj = world.scene.objects_of(category)[0]
    view = look_at_object(world, obj)
    assert view is not None
    return AgentState(view.x_m, view.y_m, view.yaw_rad + math.pi)


def bridged_sim(scene: Scene) -> SimEnv:
    """A 320x240 simulator of scene at an easy start for finding the bed (behind a bridge)."""
    from ranger.envs.sim.config import CameraConfig, SimConfig

    world = SimWorld(scene, SimConfig(camera=CameraConfig(320, 240)))
    env = SimEnv(world, seed=0)
    env.reset(easy_start(world, "bed"))
    return env


def tuned(preset: Preset, section: str, **fields: Any) -> Preset:
    """preset with some fields of one navigator config section replaced, e.g.
    tuned(p, "settings", stuck_min_hits=(10,)) for NavigatorConfig.settings."""
    nav = preset.navigator
    return replace(
        preset, navigator=replace(nav, **{section: replace(getattr(nav, section), **fields)})
    )


def robot_model_settings(robot_url: str, tiny_models: dict[str, Path]) -> ServerSettings:
    """Server settings that drive the robot at robot_url with the paper preset's models,
    tiny random ones from the tiny_models fixture, offline on the CPU."""
    return ServerSettings(
        robot_url=robot_url,
        preset="paper",
        detector_model=str(tiny_models["grounding_dino"]),
        segmenter_model=str(tiny_models["sam"]),
        embedder_model=str(tiny_models["clip"]),
        models_offline=True,
        device="cpu",
        output_dir=None,
    )
