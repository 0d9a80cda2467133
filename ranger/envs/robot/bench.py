"""Loop rate over the HTTP robot bridge on loopback against the in-process simulator, on
the same episode (scene, start, seeds): steps per second of the whole navigator loop.

Both runs use the simulator's semantic sensor (of the bridged simulator) and depth + pose
geometry: in-process from the simulator's truth, over HTTP from the bridge's depth PNG and
odometry, so the difference is the bridge (JPEG + PNG + JSON over HTTP per step).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.episodes import SceneRef, generate_episodes
from ranger.envs.sim.generator import generate_scene
from ranger.perception.sim_sensor import SimPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder


@dataclass(frozen=True)
class LoopRate:
    """One run: where the robot was, steps taken, wall time and rate."""

    robot: str
    steps: int
    wall_s: float

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s if self.wall_s > 0 else 0.0


def run_http_bench(
    scene_seed: int = 0, max_steps: int = 100, width: int = 640, height: int = 480
) -> list[LoopRate]:
    """The first episode of a scene, in-process and over the bridge on 127.0.0.1."""
    from ranger.envs.robot.http_env import HttpRobotConfig, HttpRobotEnv
    from ranger.envs.robot.sim_bridge import LoopbackServer, SimBridge
    from ranger.envs.sim.agent import AgentState
    from ranger.presets import build_robot_navigator, build_sim_navigator, get_preset

    world = SimWorld(
        generate_scene(SceneConfig(seed=scene_seed)), SimConfig(camera=CameraConfig(width, height))
    )
    ep = generate_episodes(world, SceneRef(seed=scene_seed), 1, scene_seed)[0]
    start = AgentState(ep.start_x_m, ep.start_y_m, ep.start_yaw_rad)
    text = MiniLMTextEncoder()
    preset = get_preset("privileged")
    query = ep.category.replace("_", " ")
    out = []

    env = SimEnv(world, seed=0)
    env.reset(start)
    nav = build_sim_navigator(preset, env, text)
    t0 = time.perf_counter()
    res = nav.find(query, max_steps)
    out.append(LoopRate("in-process simulator", res.steps, time.perf_counter() - t0))

    env = SimEnv(world, seed=0)
    env.reset(start)
    server = LoopbackServer(SimBridge(env).app())
    server.start()
    robot = HttpRobotEnv(HttpRobotConfig(server.url))
    try:
        perception = SimPerceptionConfig().setup(env.privileged, text)
        nav = build_robot_navigator(preset, robot, perception)
        t0 = time.perf_counter()
        res = nav.find(query, max_steps)
        out.append(LoopRate("HTTP bridge, loopback", res.steps, time.perf_counter() - t0))
    finally:
        robot.close()
        server.stop()
    return out


def format_http_table(rows: list[LoopRate]) -> str:
    head = f"{'robot':<24} {'steps':>6} {'wall s':>8} {'steps/s':>8} {'ms/step':>8}"
    lines = [head, "-" * len(head)]
    for r in rows:
        ms = 1e3 * r.wall_s / max(1, r.steps)
        lines.append(
            f"{r.robot:<24} {r.steps:>6} {r.wall_s:>8.1f} {r.steps_per_s:>8.1f} {ms:>8.1f}"
        )
    return "\n".join(lines)
