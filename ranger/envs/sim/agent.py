"""Agent kinematics: Habitat ObjectNav actions, actuation noise and collisions.

Collisions *stop* the agent (no sliding along walls): a blocked move_forward advances in
2 cm sub-steps along the actual (noisy) displacement and halts at the last navigable point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ranger.camera import T_world_cam_from_agent
from ranger.envs.base import Action
from ranger.envs.sim.config import ActuationNoiseConfig, AgentConfig
from ranger.envs.sim.navgrid import NavGrid

_SUBSTEP_M = 0.02


@dataclass(frozen=True)
class AgentState:
    """True agent state: position on the floor (meters), yaw CCW from +x and camera pitch
    (positive up), radians."""

    x_m: float
    y_m: float
    yaw_rad: float
    pitch_rad: float = 0.0

    def T_world_cam(self, camera_height_m: float) -> np.ndarray:
        return T_world_cam_from_agent(
            self.x_m, self.y_m, self.yaw_rad, self.pitch_rad, camera_height_m
        )


@dataclass(frozen=True)
class StepOutcome:
    state: AgentState
    collided: bool
    distance_m: float


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def apply_action(
    state: AgentState,
    action: Action,
    grid: NavGrid,
    agent: AgentConfig,
    noise: ActuationNoiseConfig,
    rng: np.random.Generator,
) -> StepOutcome:
    """The true next state after a commanded action."""
    on = noise.enabled

    def g(sigma: float) -> float:
        return float(rng.normal(0.0, sigma)) if on and sigma > 0 else 0.0

    if action == Action.MOVE_FORWARD:
        fwd = agent.forward_step_m + g(noise.forward_sigma_m)
        lat = g(noise.lateral_sigma_m)
        dyaw = math.radians(g(noise.forward_yaw_sigma_deg))
        c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
        return _translate(state, fwd * c - lat * s, fwd * s + lat * c, dyaw, grid)
    if action in (Action.TURN_LEFT, Action.TURN_RIGHT):
        sign = 1.0 if action == Action.TURN_LEFT else -1.0
        dyaw = sign * agent.turn_angle_rad + math.radians(g(noise.turn_sigma_deg))
        dx, dy = g(noise.turn_translation_sigma_m), g(noise.turn_translation_sigma_m)
        out = _translate(state, dx, dy, dyaw, grid)
        return StepOutcome(out.state, False, out.distance_m)
    if action in (Action.LOOK_UP, Action.LOOK_DOWN):
        sign = 1.0 if action == Action.LOOK_UP else -1.0
        lim = math.radians(agent.max_tilt_deg)
        pitch = min(max(state.pitch_rad + sign * agent.tilt_angle_rad, -lim), lim)
        return StepOutcome(replace(state, pitch_rad=pitch), False, 0.0)
    return StepOutcome(state, False, 0.0)


def _translate(state: AgentState, dx: float, dy: float, dyaw: float, grid: NavGrid) -> StepOutcome:
    dist = math.hypot(dx, dy)
    n = max(1, math.ceil(dist / _SUBSTEP_M))
    x, y = state.x_m, state.y_m
    collided = False
    for k in range(1, n + 1):
        nx, ny = state.x_m + dx * k / n, state.y_m + dy * k / n
        if not grid.is_navigable(nx, ny):
            collided = True
            break
        x, y = nx, ny
    moved = math.hypot(x - state.x_m, y - state.y_m)
    return StepOutcome(
        AgentState(x, y, _wrap(state.yaw_rad + dyaw), state.pitch_rad), collided, moved
    )
