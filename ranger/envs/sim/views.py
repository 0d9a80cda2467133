"""Camera placements that show a chosen object (for demos, docs and tests)."""

from __future__ import annotations

import math

import numpy as np

from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.raycast import first_instance
from ranger.envs.sim.scene import SceneObject


def look_at_object(
    world: SimWorld, obj: SceneObject, min_m: float = 1.3, max_m: float = 3.2
) -> AgentState | None:
    """A navigable agent pose min_m..max_m from the object with a clear line of sight to its
    centre, facing it (pitched down for low objects); None if there is none."""
    grid = world.navgrid
    rows, cols = np.nonzero(grid.navigable)
    xs, ys = grid.to_world(rows, cols)
    cx, cy, cz = obj.center
    d = np.hypot(xs - cx, ys - cy)
    ok = (d >= min_m) & (d <= max_m)
    if obj.room_id >= 0 and world.scene.rooms:
        r = world.scene.rooms[obj.room_id]
        ok &= (xs >= r.x_min) & (xs <= r.x_max) & (ys >= r.y_min) & (ys <= r.y_max)
    if not ok.any():
        return None
    xs, ys, d = xs[ok], ys[ok], d[ok]
    h = world.config.agent.camera_height_m
    origins = np.stack([xs, ys, np.full_like(xs, h)], 1)
    dirs = np.array([cx, cy, cz]) - origins
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    rays = np.hstack([origins, dirs])
    hit = first_instance(world.raycasting_scene, rays, world.scene.face_instance) == obj.id
    if not hit.any():
        return None
    # prefer the most frontal view at a middle distance
    score = -np.abs(d - (min_m + max_m) / 2)
    k = int(np.argmax(np.where(hit, score, -np.inf)))
    yaw = math.atan2(cy - ys[k], cx - xs[k])
    pitch = -math.radians(30) if cz < 0.5 and d[k] < 2.0 else 0.0
    return AgentState(float(xs[k]), float(ys[k]), yaw, pitch)
