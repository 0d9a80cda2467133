"""The reference HTTP robot bridge: serve the built-in simulator as a "remote robot".

    python examples/sim_http_bridge.py --port 8770 --scene-seed 0
    ranger-mcp --robot-url http://127.0.0.1:8770 --preset paper   # needs the model weights

The protocol is in docs/robot_http_bridge.md (and ranger/envs/robot/protocol.py). A real
robot implements the same endpoints; this one serves the simulator's RGB, depth and pose.
It binds 127.0.0.1 only: a robot bridge must not be open to the network.
"""

from __future__ import annotations

import argparse

import uvicorn

from ranger.envs.robot.sim_bridge import SimBridge
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.generator import generate_scene


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--port", type=int, default=8770)
    ap.add_argument("--scene-seed", type=int, default=0)
    ap.add_argument("--start-seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    a = ap.parse_args()
    world = SimWorld(
        generate_scene(SceneConfig(seed=a.scene_seed)),
        SimConfig(camera=CameraConfig(a.width, a.height)),
    )
    env = SimEnv(world, seed=a.start_seed)
    env.reset()
    uvicorn.run(SimBridge(env).app(), host="127.0.0.1", port=a.port, log_level="info")


if __name__ == "__main__":
    main()
