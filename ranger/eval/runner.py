"""Benchmark runner: a preset on a seeded ObjectNav episode set, metrics from ground truth.

Scenes are generated with seeds seed, seed + 1, ..., episodes with the episode seed `seed`.
Metrics come from the simulator's privileged interface only (true position, geodesic
distances, path walked), never from what the agent believes.
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from ranger.context.prior import PriorMap
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.bench import git_commit
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.episodes import Episode, SceneRef, generate_episodes
from ranger.envs.sim.generator import generate_scene
from ranger.eval.metrics import episode_metrics
from ranger.navigator import StopReason
from ranger.perception.base import Perception
from ranger.perception.models.config import ModelPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import Preset, build_sim_navigator, get_preset
from ranger.viz.rerun_log import RerunLogger, RerunTarget


@dataclass(frozen=True)
class EvalConfig:
    """What to run: preset (a name or a Preset), scene / episode counts, seed, step limit,
    camera size, and where rerun recordings go (one per episode, with ground-truth
    overlays)."""

    preset: str | Preset
    scenes: int = 10
    episodes_per_scene: int = 5
    seed: int = 0
    max_steps: int = 300
    width: int = 640
    height: int = 480
    rerun: RerunTarget = field(default_factory=RerunTarget)


@dataclass(frozen=True)
class EpisodeRecord:
    episode_id: str
    scene_seed: int
    category: str
    success: float
    spl: float
    soft_spl: float
    dtg_m: float
    steps: int
    path_length_m: float
    geodesic_distance_m: float
    reason: str
    stopped_at: str | None
    step_ms_median: float
    keyframes: int
    wall_s: float
    rerun_ms_median: float | None = None
    context_attached: bool | None = None  # with a contextual video: whether it attached
    context_attach_step: int | None = None
    collisions: int = 0  # forward moves stopped by something (simulator ground truth)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_episode(
    world: SimWorld,
    episode: Episode,
    preset: Preset,
    text: MiniLMTextEncoder,
    max_steps: int,
    seed: int,
    rerun: RerunTarget | None = None,
    perception: Perception | None = None,
    prior: PriorMap | None = None,
) -> tuple[EpisodeRecord, list[float]]:
    """One episode; returns its record and the agent-side step times (ms). perception:
    loaded models shared between episodes (model presets only); prior: a contextual video's
    map, added before the episode starts (it attaches when the robot recognises it)."""
    env = SimEnv(world, seed=seed)
    env.reset(AgentState(episode.start_x_m, episode.start_y_m, episode.start_yaw_rad))
    nav = build_sim_navigator(
        preset, env, text, seed=seed, perception=perception, goal_category=episode.category
    )
    if prior is not None:
        nav.look()
        nav.add_prior(prior)
    truth = env.privileged
    logger = None
    true_xy: list[tuple[float, float]] = [(truth.state.x_m, truth.state.y_m)]
    if rerun is not None and rerun.enabled:
        logger = RerunLogger(rerun.for_episode(episode.episode_id), episode.episode_id).attach(nav)
        nav.subscribe(lambda _: true_xy.append((truth.state.x_m, truth.state.y_m)))
    t0 = time.perf_counter()
    try:
        res = nav.find(episode.category.replace("_", " "), max_steps)
    finally:
        wall = time.perf_counter() - t0
        if logger is not None:
            targets = [
                (np.asarray(o.bbox_min), np.asarray(o.bbox_max))
                for o in world.scene.objects_of(episode.category)
            ]
            logger.log_ground_truth(true_xy, targets, f"true {episode.category}")
            logger.close()
    final = world.geodesic_to_goal(episode.category, truth.state.x_m, truth.state.y_m)
    m = episode_metrics(
        res.reason == StopReason.REACHED,
        episode.geodesic_distance_m,
        final,
        truth.path_length_m,
        res.steps,
    )
    rec = EpisodeRecord(
        episode.episode_id,
        episode.scene.seed if episode.scene.seed is not None else -1,
        episode.category,
        m.success,
        m.spl,
        m.soft_spl,
        float(final),
        res.steps,
        truth.path_length_m,
        episode.geodesic_distance_m,
        res.reason.value,
        res.object.label if res.object else None,
        float(np.median(res.agent_step_ms)) if res.agent_step_ms else 0.0,
        len(nav.memory),
        wall,
        float(np.median(logger.step_ms)) if logger is not None and logger.step_ms else None,
        nav.attachments[0].attached if prior is not None else None,
        nav.attachments[0].step if prior is not None else None,
        collisions=truth.collisions,
    )
    return rec, list(res.agent_step_ms)


def run_eval(
    cfg: EvalConfig, progress: Callable[[EpisodeRecord, int, int], None] | None = None
) -> dict[str, object]:
    """Run the benchmark; returns the report (see `ranger eval --help` for the fields)."""
    preset = cfg.preset if isinstance(cfg.preset, Preset) else get_preset(cfg.preset)
    if cfg.scenes < 1 or cfg.episodes_per_scene < 1 or cfg.max_steps < 1:
        raise ValueError("scenes, episodes_per_scene and max_steps must be >= 1")
    # models load once, before the first episode (a missing one fails here)
    shared = (
        preset.perception.setup() if isinstance(preset.perception, ModelPerceptionConfig) else None
    )
    text = MiniLMTextEncoder()
    sim_cfg = SimConfig(camera=CameraConfig(cfg.width, cfg.height))
    records: list[EpisodeRecord] = []
    times: list[float] = []
    total = cfg.scenes * cfg.episodes_per_scene
    for i in range(cfg.scenes):
        scene_seed = cfg.seed + i
        world = SimWorld(generate_scene(SceneConfig(seed=scene_seed)), sim_cfg)
        episodes = generate_episodes(
            world, SceneRef(seed=scene_seed), cfg.episodes_per_scene, cfg.seed
        )
        for k, ep in enumerate(episodes):
            rec, t = run_episode(
                world,
                ep,
                preset,
                text,
                cfg.max_steps,
                seed=cfg.seed * 1000 + i * 100 + k,
                rerun=cfg.rerun,
                perception=shared,
            )
            records.append(rec)
            times.extend(t)
            if progress is not None:
                progress(rec, len(records), total)
    return summarize(cfg, preset, preset.name, records, times)


def summarize(
    cfg: EvalConfig,
    preset: Preset,
    name: str,
    records: list[EpisodeRecord],
    times: list[float],
) -> dict[str, object]:
    """The report of a run: metrics over its episode records (see `ranger eval --help`)."""
    arr = {
        k: np.array([getattr(r, k) for r in records], dtype=np.float64)
        for k in ("success", "spl", "soft_spl", "dtg_m", "steps", "collisions")
    }
    return {
        "preset": name,
        "seed": cfg.seed,
        "scenes": cfg.scenes,
        "episodes_per_scene": cfg.episodes_per_scene,
        "max_steps": cfg.max_steps,
        "resolution": f"{cfg.width}x{cfg.height}",
        "episodes": len(records),
        "sr": float(arr["success"].mean()),
        "spl": float(arr["spl"].mean()),
        "soft_spl": float(arr["soft_spl"].mean()),
        "dtg": float(np.nanmean(np.where(np.isfinite(arr["dtg_m"]), arr["dtg_m"], np.nan))),
        "mean_steps": float(arr["steps"].mean()),
        "collisions_mean": float(arr["collisions"].mean()),
        "step_ms_median": float(np.median(times)) if times else 0.0,
        "step_ms_p90": float(np.percentile(times, 90)) if times else 0.0,
        "peak_rss_mb": _peak_rss_mb(),
        "keyframes_mean": float(np.mean([r.keyframes for r in records])),
        "wall_ms_per_step": 1e3 * sum(r.wall_s for r in records) / max(1, int(arr["steps"].sum())),
        "rerun": cfg.rerun.mode.value,
        "rerun_ms_median": (
            float(np.median(rr_ms))
            if (rr_ms := [r.rerun_ms_median for r in records if r.rerun_ms_median is not None])
            else None
        ),
        "commit": git_commit(),
        "perception": (
            "models: " + ", ".join(preset.perception.model_refs())
            if isinstance(preset.perception, ModelPerceptionConfig)
            else "simulator semantic sensor with its seeded noise model (stand-in for GroundingDINO/SAM/CLIP)"
        ),
        "records": [asdict(r) for r in records],
    }


def format_table(reports: list[dict[str, object]]) -> str:
    """A plain-text table of reports, one row each."""
    head = f"{'preset':<30} {'eps':>4} {'SR':>6} {'SPL':>6} {'SoftSPL':>8} {'DTG':>6} {'steps':>6} {'bumps':>6} {'ms p50':>7} {'ms p90':>7} {'RSS MB':>7} {'KFs':>5}"
    lines = [head, "-" * len(head)]
    for r in reports:
        lines.append(
            f"{r['preset']!s:<30} {r['episodes']:>4} {r['sr']:>6.3f} {r['spl']:>6.3f} {r['soft_spl']:>8.3f} {r['dtg']:>6.2f} "
            f"{r['mean_steps']:>6.1f} {r['collisions_mean']:>6.1f} {r['step_ms_median']:>7.1f} {r['step_ms_p90']:>7.1f} {r['peak_rss_mb']:>7.0f} {r['keyframes_mean']:>5.1f}"
        )
    return "\n".join(lines)
