"""Simulator micro-benchmark: scene build and render times on this machine."""

from __future__ import annotations

import math
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from ranger.camera import T_world_cam_from_agent
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.navgrid import build_navgrid
from ranger.envs.sim.renderer import Renderer


def git_commit(cwd: Path | None = None) -> str:
    """The current git commit of the working tree, or "unknown"."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=cwd or Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd or Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if out.returncode != 0:
        return "unknown"
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def run_bench(num_rooms: int = 6, seeds: int = 5, renders: int = 40) -> dict[str, object]:
    """Median scene build (generation + ray-casting BVH), navgrid build and render times (ms)."""
    build_ms, nav_ms = [], []
    scenes = []
    for s in range(seeds):
        t0 = time.perf_counter()
        scene = generate_scene(SceneConfig(seed=s, num_rooms=num_rooms))
        Renderer(scene, CameraConfig(64, 48).intrinsics())
        build_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        build_navgrid(scene, 0.18)
        nav_ms.append((time.perf_counter() - t0) * 1e3)
        scenes.append(scene)
    result: dict[str, object] = {
        "commit": git_commit(),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "num_rooms": num_rooms,
        "scene_triangles_median": int(np.median([len(s.triangles) for s in scenes])),
        "scene_build_ms_median": float(np.median(build_ms)),
        "navgrid_build_ms_median": float(np.median(nav_ms)),
    }
    world = SimWorld(scenes[0], SimConfig())
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(world.navgrid.navigable)
    poses = []
    for _ in range(renders):
        k = int(rng.integers(len(rows)))
        px, py = world.navgrid.to_world(rows[k], cols[k])
        poses.append((float(px), float(py), float(rng.uniform(-math.pi, math.pi))))
    for w, h in ((160, 120), (320, 240), (640, 480)):
        r = Renderer(scenes[0], CameraConfig(w, h).intrinsics())
        t0 = time.perf_counter()
        r.render(T_world_cam_from_agent(*poses[0], 0.0, 0.88))  # compiles the shading kernel once
        first = (time.perf_counter() - t0) * 1e3
        ts = []
        for x, y, yaw in poses:
            T = T_world_cam_from_agent(x, y, yaw, 0.0, 0.88)
            t0 = time.perf_counter()
            r.render(T)
            ts.append((time.perf_counter() - t0) * 1e3)
        result[f"render_{w}x{h}_ms_median"] = float(np.median(ts))
        result[f"render_{w}x{h}_ms_p90"] = float(np.percentile(ts, 90))
        result[f"render_{w}x{h}_first_call_ms"] = first
    return result
