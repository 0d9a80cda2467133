"""Agent kinematics: actions, noise, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ranger.envs.base import Action
from ranger.envs.sim.agent import AgentState, apply_action
from ranger.envs.sim.config import ActuationNoiseConfig, AgentConfig, CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.navgrid import _sample_surface


def _central_state(world: SimWorld) -> AgentState:
    g = world.navgrid
    best = np.unravel_index(np.argmax(np.where(g.navigable, g.clearance_m, 0)), g.shape)
    x, y = g.to_world(best[0], best[1])
    return AgentState(float(x), float(y), 0.0)


def test_noise_free_actions_are_exact(small_world) -> None:  # type: ignore[no-untyped-def]
    s = _central_state(small_world)
    off = ActuationNoiseConfig(enabled=False)
    rng = np.random.default_rng(0)
    out = apply_action(s, Action.TURN_LEFT, small_world.navgrid, AgentConfig(), off, rng)
    assert out.state.yaw_rad == pytest.approx(math.radians(30))
    assert (out.state.x_m, out.state.y_m) == (s.x_m, s.y_m)
    out = apply_action(s, Action.LOOK_DOWN, small_world.navgrid, AgentConfig(), off, rng)
    assert out.state.pitch_rad == pytest.approx(-math.radians(30))
    for _ in range(3):
        out = apply_action(
            out.state, Action.LOOK_DOWN, small_world.navgrid, AgentConfig(), off, rng
        )
    assert out.state.pitch_rad == pytest.approx(-math.radians(60))  # clamped at max_tilt_deg
    out = apply_action(s, Action.MOVE_FORWARD, small_world.navgrid, AgentConfig(), off, rng)
    if not out.collided:
        assert out.state.x_m - s.x_m == pytest.approx(0.25, abs=1e-9)
    out = apply_action(s, Action.STOP, small_world.navgrid, AgentConfig(), off, rng)
    assert out.state == s


def test_noise_is_seeded_and_of_documented_size(small_world) -> None:  # type: ignore[no-untyped-def]
    s = _central_state(small_world)
    on = ActuationNoiseConfig()

    def turns(seed: int) -> list[float]:
        rng = np.random.default_rng(seed)
        return [
            apply_action(
                s, Action.TURN_RIGHT, small_world.navgrid, AgentConfig(), on, rng
            ).state.yaw_rad
            for _ in range(200)
        ]

    a, b = turns(3), turns(3)
    assert a == b
    err = np.degrees(np.array(a) + math.radians(30))
    assert 1.0 < err.std() < 3.5 and abs(err.mean()) < 0.6


def test_random_walk_never_enters_obstacles(small_world) -> None:  # type: ignore[no-untyped-def]
    w = small_world
    env = SimEnv(w, seed=5)
    env.reset()
    rng = np.random.default_rng(1)
    actions = [Action.MOVE_FORWARD] * 5 + [Action.TURN_LEFT, Action.TURN_RIGHT]
    pts = _sample_surface(w.scene, 0.02)
    band = pts[(pts[:, 2] > 0.05) & (pts[:, 2] < 1.5)][:, :2]
    collisions = 0
    positions = []
    for _ in range(1500):
        env.act(actions[int(rng.integers(len(actions)))])
        st = env.privileged.state
        positions.append((st.x_m, st.y_m))
        collisions += env.privileged.last_collided
        assert w.navgrid.is_navigable(st.x_m, st.y_m)
    p = np.array(positions)
    # body radius honoured to within one 5 cm grid cell against the true geometry
    d = np.min(np.linalg.norm(p[:, None, :] - band[None, ::7, :], axis=2), axis=1)
    assert d.min() > w.config.agent.radius_m - w.config.nav_resolution_m
    assert collisions > 0  # the walk did bump into things
    assert env.privileged.collisions == collisions  # the count the eval reports
    env.reset()
    assert env.privileged.collisions == 0


def test_blocked_move_stops_at_contact(small_world) -> None:  # type: ignore[no-untyped-def]
    s = _central_state(small_world)
    off = ActuationNoiseConfig(enabled=False)
    state = s
    rng = np.random.default_rng(0)
    for _ in range(200):
        out = apply_action(state, Action.MOVE_FORWARD, small_world.navgrid, AgentConfig(), off, rng)
        if out.collided:
            assert out.distance_m < 0.25
            assert small_world.navgrid.is_navigable(out.state.x_m, out.state.y_m)
            again = apply_action(
                out.state, Action.MOVE_FORWARD, small_world.navgrid, AgentConfig(), off, rng
            )
            assert again.collided and again.distance_m < 0.02 + 1e-9
            return
        state = out.state
    pytest.fail("never reached a wall")


def test_env_exposes_only_robot_interface(small_scene) -> None:  # type: ignore[no-untyped-def]
    world = SimWorld(small_scene, SimConfig(camera=CameraConfig(64, 48)))
    env = SimEnv(world)
    with pytest.raises(RuntimeError, match="reset"):
        env.observe()
    f = env.reset()
    assert f.rgb.shape == (48, 64, 3) and f.index == 0
    env.act(Action.TURN_LEFT)
    f2 = env.observe()
    assert f2.index == 1 and not np.array_equal(f.rgb, f2.rgb)
    assert env.camera_height_m == pytest.approx(0.88)
    assert env.intrinsics.width == 64
    with pytest.raises(ValueError, match="not navigable"):
        env.reset(AgentState(-100.0, -100.0, 0.0))
