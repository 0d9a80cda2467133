"""The simulated environment: the robot-facing interface plus an explicit privileged one."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
import open3d as o3d

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.envs.sim.agent import AgentState, apply_action
from ranger.envs.sim.config import SimConfig
from ranger.envs.sim.navgrid import NavGrid, build_navgrid, view_points
from ranger.envs.sim.renderer import LabelOutput, Renderer, RenderOutput
from ranger.envs.sim.scene import Scene


@dataclass(frozen=True, eq=False)
class CategoryGoal:
    """Ground truth for one goal category: its instances, their view points and the geodesic
    distance field (meters) to the nearest view point."""

    category: str
    object_ids: tuple[int, ...]
    view_points: np.ndarray
    distance_field: np.ndarray

    @property
    def present(self) -> bool:
        """Whether some instance is seen from a navigable cell (so an episode can have it
        as its goal)."""
        return bool(self.view_points.any())


class SimWorld:
    """Scene + renderer + navigation grid, shared by environments and evaluation."""

    def __init__(
        self, scene: Scene, config: SimConfig | None = None, navgrid: NavGrid | None = None
    ) -> None:
        self.scene = scene
        self.config = config or SimConfig()
        self.renderer = Renderer(scene, self.config.camera.intrinsics())
        self.navgrid = navgrid or build_navgrid(
            scene, self.config.agent.radius_m, self.config.nav_resolution_m
        )
        self._goals: dict[str, CategoryGoal] = {}

    @property
    def raycasting_scene(self) -> o3d.t.geometry.RaycastingScene:
        return self.renderer.raycasting_scene

    def goal(self, category: str) -> CategoryGoal:
        """View points and distance field of a category (cached); empty when absent."""
        if category not in self._goals:
            mask = np.zeros(self.navgrid.shape, dtype=bool)
            objs = self.scene.objects_of(category)
            for o in objs:
                mask |= view_points(
                    self.scene,
                    self.navgrid,
                    o,
                    self.raycasting_scene,
                    self.config.agent.camera_height_m,
                )
            self._goals[category] = CategoryGoal(
                category, tuple(o.id for o in objs), mask, self.navgrid.geodesic_field(mask)
            )
        return self._goals[category]

    def geodesic_to_goal(self, category: str, x_m: float, y_m: float) -> float:
        g = self.goal(category)
        return self.navgrid.field_at(g.distance_field, x_m, y_m)


@dataclass(frozen=True)
class TrueGoalDistance:
    """The geodesic distance (meters) from a world point to the nearest view point of a
    category's objects: ground truth for the oracle-frontier bound (a GoalDistance; the
    privileged presets' map frame is the simulator's world frame)."""

    world: SimWorld
    category: str

    def distance_m(self, xy: tuple[float, float]) -> float:
        return self.world.geodesic_to_goal(self.category, xy[0], xy[1])


class SimView(Protocol):
    """What the simulator's semantic sensor reads: the world and the ground-truth images of
    the frame being processed (a running SimEnv's, or a tour video's being played back)."""

    @property
    def world(self) -> SimWorld: ...

    @property
    def frame_index(self) -> int: ...

    def render(self) -> LabelOutput: ...


class SimPrivileged:
    """Ground truth of a running SimEnv. Evaluation and the privileged baseline only."""

    def __init__(self, env: SimEnv) -> None:
        self._env = env

    @property
    def world(self) -> SimWorld:
        return self._env.world

    @property
    def state(self) -> AgentState:
        return self._env._require_state()

    @property
    def T_world_cam(self) -> np.ndarray:
        return self.state.T_world_cam(self._env.camera_height_m)

    @property
    def last_collided(self) -> bool:
        return self._env._last_collided

    @property
    def path_length_m(self) -> float:
        return self._env._path_length_m

    @property
    def collisions(self) -> int:
        """Actions since the last reset that ran into something (a forward move stopped)."""
        return self._env._collisions

    @property
    def frame_index(self) -> int:
        """Index of the frame that observe() returns now."""
        return self._env._frame_index

    def render(self) -> RenderOutput:
        """Depth, instance and category images of the current view (same hits as the RGB)."""
        return self._env._render()


class SimEnv:
    """Built-in simulated robot: RGB frames out, discrete actions in.

    Only `observe`, `act`, `intrinsics` and `camera_height_m` are the robot's; `privileged`
    exposes ground truth and must not be used by the RGB-only stack.
    """

    def __init__(self, world: SimWorld, seed: int | None = None) -> None:
        self.world = world
        cfg = world.config
        self._rng = np.random.default_rng(cfg.seed if seed is None else seed)
        self._state: AgentState | None = None
        self._frame_index = 0
        self._cache: tuple[AgentState, RenderOutput] | None = None
        self._last_collided = False
        self._path_length_m = 0.0
        self._collisions = 0

    @cached_property
    def privileged(self) -> SimPrivileged:
        return SimPrivileged(self)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self.world.renderer.intrinsics

    @property
    def camera_height_m(self) -> float:
        return self.world.config.agent.camera_height_m

    def reset(self, start: AgentState | None = None) -> Frame:
        """Place the agent (a random navigable pose when start is None) and return its view."""
        if start is None:
            rows, cols = np.nonzero(self.world.navgrid.navigable)
            k = int(self._rng.integers(len(rows)))
            xs, ys = self.world.navgrid.to_world(rows[k], cols[k])
            start = AgentState(float(xs), float(ys), float(self._rng.uniform(-math.pi, math.pi)))
        elif not self.world.navgrid.is_navigable(start.x_m, start.y_m):
            raise ValueError(f"start ({start.x_m:.2f}, {start.y_m:.2f}) m is not navigable")
        self._state = start
        self._frame_index = 0
        self._last_collided = False
        self._path_length_m = 0.0
        self._collisions = 0
        return self.observe()

    def _require_state(self) -> AgentState:
        if self._state is None:
            raise RuntimeError("SimEnv.reset() must be called before use")
        return self._state

    def _render(self) -> RenderOutput:
        state = self._require_state()
        if self._cache is None or self._cache[0] != state:
            self._cache = (
                state,
                self.world.renderer.render(state.T_world_cam(self.camera_height_m)),
            )
        return self._cache[1]

    def observe(self) -> Frame:
        return Frame(self._render().rgb, float(self._frame_index), self._frame_index)

    def act(self, action: Action) -> None:
        cfg = self.world.config
        out = apply_action(
            self._require_state(),
            Action(action),
            self.world.navgrid,
            cfg.agent,
            cfg.noise,
            self._rng,
        )
        self._state = out.state
        self._last_collided = out.collided
        self._path_length_m += out.distance_m
        self._collisions += int(out.collided)
        self._frame_index += 1
