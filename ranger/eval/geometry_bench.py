"""Geometry benchmark: RGB-only tracking against dead reckoning on simulator trajectories.

The privileged navigator (true depth and pose, full planner) drives seeded ObjectNav
episodes with actuation noise on; every frame and commanded action is also fed to the
backends under test, which never steer. Their trajectories are compared with the true one
(ATE after a similarity alignment, scale error), their depth with the true depth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.bench import git_commit
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.episodes import SceneRef, generate_episodes
from ranger.envs.sim.generator import generate_scene
from ranger.eval.trajectory import trajectory_error
from ranger.geometry.base import CONFIDENCE_THRESHOLD, GeometryEstimate
from ranger.geometry.privileged import PrivilegedGeometry
from ranger.geometry.rgb.slam import MonocularSlam, MonocularSlamConfig
from ranger.navigator import Navigator
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_perception, get_preset

#: the backends compared: the RGB-only SLAM and its dead-reckoning ablation
DEFAULT_BACKENDS: Mapping[str, MonocularSlamConfig] = MappingProxyType(
    {
        "rgb": MonocularSlamConfig(),
        "dead-reckoning": MonocularSlamConfig(visual_correction=False, loop_closure=False),
    }
)


@dataclass(frozen=True)
class GeometryBenchConfig:
    """Scenes seed .. seed + scenes - 1, episodes per scene, step limit, camera size; query:
    what the driving navigator looks for (None: the episode's category; something the scene
    does not hold makes it explore for the whole step limit)."""

    scenes: int = 3
    episodes_per_scene: int = 2
    seed: int = 0
    max_steps: int = 300
    width: int = 640
    height: int = 480
    query: str | None = None
    backends: Mapping[str, MonocularSlamConfig] = field(
        default_factory=lambda: dict(DEFAULT_BACKENDS)
    )


@dataclass(frozen=True)
class GeometryRecord:
    """One backend on one episode."""

    episode_id: str
    backend: str
    frames: int
    ate_rmse_m: float
    scale_error: float
    ate_rigid_rmse_m: float
    final_error_m: float
    path_length_m: float
    depth_absrel_median: float
    depth_coverage: float
    lost_frames: int
    relocalisations: int
    loop_closures: int
    keyframes: int
    step_ms_median: float
    manhattan_frames: int = 0  # frames whose heading the square lines gave


class _Shadow:
    """Environment wrapper that feeds every observed frame, with the action before it, to
    the backends under test and records the true and estimated positions."""

    def __init__(self, env: SimEnv, backends: dict[str, MonocularSlam]) -> None:
        self._env = env
        self._backends = backends
        self._last: Action | None = None
        self.truth: list[tuple[float, float]] = []
        self.est: dict[str, list[tuple[float, float]]] = {k: [] for k in backends}
        self.ms: dict[str, list[float]] = {k: [] for k in backends}
        self.depth_err: dict[str, list[float]] = {k: [] for k in backends}
        self.coverage: dict[str, list[float]] = {k: [] for k in backends}

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._env.intrinsics

    @property
    def camera_height_m(self) -> float:
        return self._env.camera_height_m

    def act(self, action: Action) -> None:
        self._env.act(action)
        self._last = action

    def observe(self) -> Frame:
        frame = self._env.observe()
        s = self._env.privileged.state
        self.truth.append((s.x_m, s.y_m))
        true_depth: np.ndarray | None = None
        for name, b in self._backends.items():
            t0 = time.perf_counter()
            geo = b.track(frame, self._last)
            self.ms[name].append((time.perf_counter() - t0) * 1e3)
            self.est[name].append((float(geo.T_world_cam[0, 3]), float(geo.T_world_cam[1, 3])))
            if geo.point_map is not None:
                if true_depth is None:
                    true_depth = self._env.privileged.render().depth_m
                self._score_depth(name, geo, true_depth)
        return frame

    def _score_depth(self, name: str, geo: GeometryEstimate, true_depth: np.ndarray) -> None:
        pm = geo.point_map
        assert pm is not None
        s = pm.stride
        h, w = pm.confidence.shape
        truth = true_depth[s // 2 :: s, s // 2 :: s][:h, :w]
        ok = (pm.confidence >= CONFIDENCE_THRESHOLD) & np.isfinite(truth) & (truth > 0)
        self.coverage[name].append(float(ok.mean()))
        if ok.any():
            rel = np.abs(pm.points_cam[..., 2][ok] - truth[ok]) / truth[ok]
            self.depth_err[name].extend(rel[:: max(1, len(rel) // 200)].tolist())


def run_geometry_bench(
    cfg: GeometryBenchConfig, progress: Callable[[int, int], None] | None = None
) -> dict[str, object]:
    """Run the benchmark; returns per-backend summaries and per-episode records."""
    if cfg.scenes < 1 or cfg.episodes_per_scene < 1 or cfg.max_steps < 1:
        raise ValueError("scenes, episodes_per_scene and max_steps must be >= 1")
    text = MiniLMTextEncoder()
    driver = get_preset("privileged")
    sim_cfg = SimConfig(camera=CameraConfig(cfg.width, cfg.height))
    records: list[GeometryRecord] = []
    total = cfg.scenes * cfg.episodes_per_scene
    done = 0
    for i in range(cfg.scenes):
        scene_seed = cfg.seed + i
        world = SimWorld(generate_scene(SceneConfig(seed=scene_seed)), sim_cfg)
        for k, ep in enumerate(
            generate_episodes(world, SceneRef(seed=scene_seed), cfg.episodes_per_scene, cfg.seed)
        ):
            seed = cfg.seed * 1000 + i * 100 + k
            env = SimEnv(world, seed=seed)
            env.reset(AgentState(ep.start_x_m, ep.start_y_m, ep.start_yaw_rad))
            backends = {
                name: MonocularSlam(env.intrinsics, env.camera_height_m, c)
                for name, c in cfg.backends.items()
            }
            shadow = _Shadow(env, backends)
            perception = build_perception(driver, env, text, seed)
            nav = Navigator.with_perception(
                shadow,
                PrivilegedGeometry(env.privileged, env.intrinsics, driver.geometry_config),
                perception,
                replace(driver.navigator, settings=replace(driver.navigator.settings, seed=seed)),
            )
            nav.find(cfg.query or ep.category.replace("_", " "), cfg.max_steps)
            truth = np.asarray(shadow.truth)
            path = float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum())
            for name, b in backends.items():
                err = trajectory_error(np.asarray(shadow.est[name]), truth)
                st = b.stats
                de = shadow.depth_err[name]
                records.append(
                    GeometryRecord(
                        ep.episode_id,
                        name,
                        len(truth),
                        err.ate_rmse_m,
                        err.scale_error,
                        err.ate_rigid_rmse_m,
                        err.final_error_m,
                        path,
                        float(np.median(de)) if de else math.nan,
                        float(np.mean(shadow.coverage[name])) if shadow.coverage[name] else 0.0,
                        st.lost_frames,
                        st.relocalisations,
                        st.loop_closures,
                        st.keyframes,
                        float(np.median(shadow.ms[name])),
                        st.manhattan_frames,
                    )
                )
            done += 1
            if progress is not None:
                progress(done, total)
    summary = {}
    for name in cfg.backends:
        rs = [r for r in records if r.backend == name]
        summary[name] = {
            "episodes": len(rs),
            "frames": int(sum(r.frames for r in rs)),
            "ate_rmse_m_mean": float(np.mean([r.ate_rmse_m for r in rs])),
            "ate_rmse_m_median": float(np.median([r.ate_rmse_m for r in rs])),
            "scale_error_mean": float(np.mean([r.scale_error for r in rs])),
            "ate_rigid_rmse_m_mean": float(np.mean([r.ate_rigid_rmse_m for r in rs])),
            "depth_absrel_median": float(np.nanmedian([r.depth_absrel_median for r in rs])),
            "depth_coverage_mean": float(np.mean([r.depth_coverage for r in rs])),
            "lost_frames": int(sum(r.lost_frames for r in rs)),
            "relocalisations": int(sum(r.relocalisations for r in rs)),
            "loop_closures": int(sum(r.loop_closures for r in rs)),
            "manhattan_frames": int(sum(r.manhattan_frames for r in rs)),
            "step_ms_median": float(np.median([r.step_ms_median for r in rs])),
        }
    return {
        "seed": cfg.seed,
        "scenes": cfg.scenes,
        "episodes_per_scene": cfg.episodes_per_scene,
        "max_steps": cfg.max_steps,
        "query": cfg.query,
        "resolution": f"{cfg.width}x{cfg.height}",
        "commit": git_commit(),
        "summary": summary,
        "records": [asdict(r) for r in records],
    }


def format_geometry_table(report: dict[str, object]) -> str:
    summary = report["summary"]
    assert isinstance(summary, dict)
    head = f"{'backend':<16} {'eps':>4} {'frames':>6} {'ATE m':>7} {'ATE med':>7} {'scale err':>9} {'rigid m':>8} {'depth rel':>9} {'cover':>6} {'lost':>5} {'reloc':>5} {'loops':>5} {'square':>6} {'ms p50':>7}"
    lines = [head, "-" * len(head)]
    for name, s in summary.items():
        lines.append(
            f"{name:<16} {s['episodes']:>4} {s['frames']:>6} {s['ate_rmse_m_mean']:>7.3f} {s['ate_rmse_m_median']:>7.3f} "
            f"{s['scale_error_mean']:>9.3f} {s['ate_rigid_rmse_m_mean']:>8.3f} {s['depth_absrel_median']:>9.3f} "
            f"{s['depth_coverage_mean']:>6.3f} {s['lost_frames']:>5} {s['relocalisations']:>5} {s['loop_closures']:>5} {s['manhattan_frames']:>6} {s['step_ms_median']:>7.1f}"
        )
    return "\n".join(lines)
