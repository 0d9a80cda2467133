"""Drive the built-in simulator from Python: a random walk that saves a few frames.

Run with: .venv/bin/python examples/sim_random_walk.py --seed 3 --steps 40 --out out/walk
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from ranger.envs.base import Action
from ranger.envs.sim.config import SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.generator import generate_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--out", type=Path, default=Path("out/walk"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    world = SimWorld(generate_scene(SceneConfig(seed=args.seed)), SimConfig())
    env = SimEnv(world, seed=args.seed)
    env.reset()
    rng = np.random.default_rng(args.seed)
    actions = [Action.MOVE_FORWARD] * 3 + [Action.TURN_LEFT, Action.TURN_RIGHT]
    for step in range(args.steps):
        env.act(actions[int(rng.integers(len(actions)))])
        if step % 10 == 0:
            cv2.imwrite(
                str(args.out / f"frame_{step:03d}.png"),
                cv2.cvtColor(env.observe().rgb, cv2.COLOR_RGB2BGR),
            )
    truth = env.privileged  # ground truth, for checking only
    print(
        f"walked {truth.path_length_m:.2f} m in {args.steps} steps; now at "
        f"({truth.state.x_m:.2f}, {truth.state.y_m:.2f}); frames in {args.out}/"
    )


if __name__ == "__main__":
    main()
