"""Contextual-video benchmark: the same episodes with and without a traversal video.

Per scene: a tour video (ranger.envs.sim.video, rendered once and cached as MP4 + poses),
and starts near the tour's end point facing within 90 degrees of its last heading (so the
robot's first views partly overlap the video's last frames), with goal categories cycling
over those present. Each episode runs twice from the same seed: without the video, and with
the video previewed (decoded from the MP4, sub-sampled by motion, mapped by the preset's own
geometry) and added before the first step. Metrics from the simulator's ground truth only.

The simulator's semantic sensor stands in for the detector on the video too: it reads the
tour's recorded poses (TourPlayback), as it reads the robot's true pose live. The RGB-only
geometry never reads them; the privileged preset's geometry does (true depth and pose).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ranger.context.preview import build_prior
from ranger.context.prior import PriorMap
from ranger.context.video import open_video
from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.episodes import Episode, SceneRef
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.video import (
    TourConfig,
    TourPose,
    plan_tour,
    poses_path,
    write_tour_video,
)
from ranger.eval.runner import EpisodeRecord, EvalConfig, run_episode, summarize
from ranger.perception.base import Perception
from ranger.perception.models.config import ModelPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import Preset, SimVideoAdapter, build_sim_navigator, get_preset

#: tours of the benchmark: a level camera at the robot's height (the video geometry takes the
#: camera as level and planar, as a robot-mounted camera is), a little pitch wobble
BENCH_TOUR = TourConfig(pitch_deg=0.0, pitch_bob_deg=0.5, min_duration_s=20.0, max_duration_s=60.0)


@dataclass(frozen=True)
class ContextEvalConfig:
    """The episode set (eval: preset, scene count, episodes per scene = starts per scene,
    seed, step limit, camera), where videos are cached, and the start placement: within
    start_radius_m (straight line) of the tour's end point, facing within start_yaw_rad of
    its last heading."""

    eval: EvalConfig
    video_dir: Path
    start_radius_m: tuple[float, float] = (0.3, 1.5)
    start_yaw_rad: float = math.radians(90.0)
    tour: TourConfig = BENCH_TOUR


def tour_video(
    world: SimWorld, scene_seed: int, cfg: ContextEvalConfig
) -> tuple[Path, list[TourPose]]:
    """The scene's tour (planned from the scene seed) and its MP4, rendered if not cached."""
    return scene_tour_video(world, replace(cfg.tour, seed=scene_seed), cfg.video_dir)


def scene_tour_video(
    world: SimWorld, tour: TourConfig, video_dir: Path
) -> tuple[Path, list[TourPose]]:
    """The tour planned with tour (its seed included) and its MP4 in video_dir, rendered if
    not there yet (the name holds the scene, the frame count and the picture size)."""
    poses = plan_tour(world, tour)
    intr = world.renderer.intrinsics
    path = video_dir / f"tour_{world.scene.name}_{len(poses)}_{intr.width}x{intr.height}.mp4"
    if not path.exists() or not poses_path(path).exists():
        write_tour_video(world, poses, path, tour.fps)
    return path, poses


def contextual_episodes(
    world: SimWorld, end: TourPose, scene_ref: SceneRef, count: int, cfg: ContextEvalConfig
) -> list[Episode]:
    """Starts near the tour's end (see ContextEvalConfig); goals cycle over the categories
    present whose goal is at least 1 m (geodesic) from the start."""
    rng = np.random.default_rng([cfg.eval.seed, scene_ref.seed or 0, 0x43545856])
    grid = world.navgrid
    rows, cols = np.nonzero(grid.navigable)
    xs, ys = grid.to_world(rows, cols)
    d = np.hypot(xs - end.x_m, ys - end.y_m)
    lo, hi = cfg.start_radius_m
    cand = np.flatnonzero((d >= lo) & (d <= hi))
    if len(cand) == 0:
        cand = np.argsort(d)[:20]
    present = [c for c in OBJECTNAV_CATEGORIES if world.goal(c).present]
    order = [present[int(i)] for i in rng.permutation(len(present))]
    out: list[Episode] = []
    tries = 0
    while len(out) < count and tries < 50 * count:
        tries += 1
        k = int(cand[int(rng.integers(len(cand)))])
        x, y = float(xs[k]), float(ys[k])
        cat = order[(len(out) + tries) % len(order)]
        geo = float(world.geodesic_to_goal(cat, x, y))
        if not math.isfinite(geo) or geo < 1.0:
            continue
        objs = world.scene.objects_of(cat)
        eucl = min(math.hypot(x - o.center[0], y - o.center[1]) for o in objs)
        yaw = end.yaw_rad + float(rng.uniform(-cfg.start_yaw_rad, cfg.start_yaw_rad))
        out.append(
            Episode(
                f"{world.scene.name}-ctx{cfg.eval.seed}-{len(out):03d}",
                scene_ref,
                cat,
                x,
                y,
                math.atan2(math.sin(yaw), math.cos(yaw)),
                geo,
                eucl,
                world.goal(cat).object_ids,
            )
        )
    return out


def preview_scene(
    world: SimWorld,
    video: Path,
    preset: Preset,
    text: MiniLMTextEncoder,
    episode: Episode,
    seed: int,
    perception: Perception | None,
) -> PriorMap:
    """The preset's prior map of a tour video (built with a navigator of the preset)."""
    env = SimEnv(world, seed=seed)
    env.reset(AgentState(episode.start_x_m, episode.start_y_m, episode.start_yaw_rad))
    nav = build_sim_navigator(
        preset, env, text, seed=seed, perception=perception, goal_category=episode.category
    )
    stream = open_video(video)
    inputs = SimVideoAdapter(preset, world, text, seed).inputs(stream)
    return build_prior(nav, stream, inputs.frames, inputs.geometry, inputs.perception)


def run_context_eval(
    cfg: ContextEvalConfig,
    progress: Callable[[EpisodeRecord, int, int], None] | None = None,
) -> tuple[dict[str, object], dict[str, object]]:
    """Both reports (without, with the video) on the same episodes. The with-video report
    adds the preview figures: seconds per minute of video, frames read / used, keyframes,
    mapped area, attach rate and mean attach step."""
    ec = cfg.eval
    preset = ec.preset if isinstance(ec.preset, Preset) else get_preset(ec.preset)
    shared = (
        preset.perception.setup() if isinstance(preset.perception, ModelPerceptionConfig) else None
    )
    text = MiniLMTextEncoder()
    sim_cfg = SimConfig(camera=CameraConfig(ec.width, ec.height))
    cfg.video_dir.mkdir(parents=True, exist_ok=True)
    plain: list[EpisodeRecord] = []
    ctx: list[EpisodeRecord] = []
    t_plain: list[float] = []
    t_ctx: list[float] = []
    previews: list[PriorMap] = []
    total = 2 * ec.scenes * ec.episodes_per_scene
    for i in range(ec.scenes):
        scene_seed = ec.seed + i
        world = SimWorld(generate_scene(SceneConfig(seed=scene_seed)), sim_cfg)
        video, poses = tour_video(world, scene_seed, cfg)
        episodes = contextual_episodes(
            world, poses[-1], SceneRef(seed=scene_seed), ec.episodes_per_scene, cfg
        )
        if not episodes:
            continue
        t0 = time.perf_counter()
        prior = preview_scene(world, video, preset, text, episodes[0], ec.seed, shared)
        previews.append(replace(prior, seconds=time.perf_counter() - t0))
        for k, ep in enumerate(episodes):
            seed = ec.seed * 1000 + i * 100 + k
            for use, recs, times in ((None, plain, t_plain), (prior, ctx, t_ctx)):
                rec, t = run_episode(
                    world, ep, preset, text, ec.max_steps, seed, perception=shared, prior=use
                )
                recs.append(rec)
                times.extend(t)
                if progress is not None:
                    progress(rec, len(plain) + len(ctx), total)
    without = summarize(ec, preset, preset.name, plain, t_plain)
    with_video = summarize(ec, preset, f"{preset.name} + video", ctx, t_ctx)
    minutes = sum(p.duration_s for p in previews) / 60.0
    attached = [r for r in ctx if r.context_attached]
    with_video["context"] = {
        "videos": len(previews),
        "video_minutes": minutes,
        "preview_s_per_video_minute": sum(p.seconds for p in previews) / max(minutes, 1e-9),
        "frames_read": sum(p.frames_read for p in previews),
        "frames_used": sum(p.frames_used for p in previews),
        "keyframes_mean": float(np.mean([len(p.keyframes) for p in previews])) if previews else 0.0,
        "objects_mean": float(np.mean([len(p.objects) for p in previews])) if previews else 0.0,
        "mapped_area_m2_mean": float(np.mean([p.mapped_area_m2 for p in previews]))
        if previews
        else 0.0,
        "attach_rate": len(attached) / max(1, len(ctx)),
        "attach_step_mean": (
            float(
                np.mean(
                    [r.context_attach_step for r in attached if r.context_attach_step is not None]
                )
            )
            if attached
            else None
        ),
        "tour": f"pitch {cfg.tour.pitch_deg} deg (+-{cfg.tour.pitch_bob_deg}), {cfg.tour.speed_m_s} m/s, {cfg.tour.fps} fps",
    }
    return without, with_video
