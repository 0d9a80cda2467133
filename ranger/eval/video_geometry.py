"""Geometry benchmark on traversal videos: the RGB SLAM on each scene's tour video.

A contextual video is mapped with no commanded motion (the SLAM predicts at constant
velocity), so its drift is not the robot's. Each scene's tour (the one the contextual eval
uses, rendered once into a folder) is read as a preview reads it (motion-selected frames of
the MP4) and tracked by a fresh SLAM for a level video camera at the robot's height; the
kept frames' poses are compared with the tour's recorded ones: ATE after a similarity and
after a rigid alignment, scale error, and the heading error (about the mean offset: a
heading error turns every object and wall far from where it was made).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ranger.context.video import open_video
from ranger.envs.sim.bench import git_commit
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.envs.sim.video import TourConfig
from ranger.eval.context import BENCH_TOUR, scene_tour_video
from ranger.eval.trajectory import trajectory_error
from ranger.geometry.rgb.config import video_config
from ranger.geometry.rgb.slam import MonocularSlam, MonocularSlamConfig
from ranger.planning.fmm import Pose2D, wrap_angle


@dataclass(frozen=True)
class VideoBenchConfig:
    """Scenes seed .. seed + scenes - 1, their tour videos' folder (rendered there when
    missing), camera size, the tour's pacing and the SLAM's configuration."""

    video_dir: Path
    scenes: int = 3
    seed: int = 0
    width: int = 640
    height: int = 480
    tour: TourConfig = BENCH_TOUR
    slam: MonocularSlamConfig = field(default_factory=MonocularSlamConfig)


@dataclass(frozen=True)
class VideoGeometryRecord:
    """The SLAM on one tour video (positions in meters, headings in degrees)."""

    video: str
    frames_read: int
    frames_used: int
    path_length_m: float
    ate_rmse_m: float
    scale_error: float
    ate_rigid_rmse_m: float
    final_error_m: float
    heading_rmse_deg: float
    heading_max_deg: float
    lost_frames: int
    relocalisations: int
    loop_closures: int
    keyframes: int
    step_ms_median: float
    manhattan_frames: int = 0  # frames whose heading the square lines gave


def heading_errors_rad(est_yaw: np.ndarray, ref_yaw: np.ndarray) -> np.ndarray:
    """Heading errors (radians, wrapped) after removing the mean heading offset (the
    estimate's frame is arbitrary; a position alignment is ill-posed for a short or
    straight path, and a look-around has none)."""
    d = np.asarray(est_yaw, float) - np.asarray(ref_yaw, float)
    offset = math.atan2(float(np.sin(d).mean()), float(np.cos(d).mean()))
    return np.array([wrap_angle(float(x - offset)) for x in d])


def run_video_geometry_bench(
    cfg: VideoBenchConfig, progress: Callable[[int, int], None] | None = None
) -> dict[str, object]:
    """Run the SLAM on each scene's tour video; returns a summary and one record per video."""
    if cfg.scenes < 1:
        raise ValueError("scenes must be >= 1")
    sim_cfg = SimConfig(camera=CameraConfig(cfg.width, cfg.height))
    records: list[VideoGeometryRecord] = []
    for i in range(cfg.scenes):
        scene_seed = cfg.seed + i
        world = SimWorld(generate_scene(SceneConfig(seed=scene_seed)), sim_cfg)
        path, poses = scene_tour_video(world, replace(cfg.tour, seed=scene_seed), cfg.video_dir)
        intr = world.renderer.intrinsics
        h = world.config.agent.camera_height_m
        # configured as a preview's SLAM is (MonocularSlam.for_video)
        slam = MonocularSlam(intr, h, video_config(cfg.slam), math.radians(cfg.tour.pitch_deg))
        stream = open_video(path)
        est, ref, ms = [], [], []
        for frame in stream:
            t0 = time.perf_counter()
            geo = slam.track(frame, None)
            ms.append((time.perf_counter() - t0) * 1e3)
            p = Pose2D.from_T_world_cam(geo.T_world_cam)
            t = Pose2D.from_T_world_cam(poses[min(frame.index, len(poses) - 1)].T_world_cam())
            est.append((p.x_m, p.y_m, p.yaw_rad))
            ref.append((t.x_m, t.y_m, t.yaw_rad))
        e, r = np.asarray(est), np.asarray(ref)
        err = trajectory_error(e[:, :2], r[:, :2])
        head = np.degrees(np.abs(heading_errors_rad(e[:, 2], r[:, 2])))
        st = slam.stats
        records.append(
            VideoGeometryRecord(
                path.name,
                stream.frames_read,
                len(e),
                float(np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1).sum()),
                err.ate_rmse_m,
                err.scale_error,
                err.ate_rigid_rmse_m,
                err.final_error_m,
                float(np.sqrt((head**2).mean())),
                float(head.max()),
                st.lost_frames,
                st.relocalisations,
                st.loop_closures,
                st.keyframes,
                float(np.median(ms)),
                st.manhattan_frames,
            )
        )
        if progress is not None:
            progress(i + 1, cfg.scenes)
    summary = {
        "videos": len(records),
        "frames_used": int(sum(r.frames_used for r in records)),
        "path_length_m_mean": float(np.mean([r.path_length_m for r in records])),
        "ate_rmse_m_mean": float(np.mean([r.ate_rmse_m for r in records])),
        "ate_rigid_rmse_m_mean": float(np.mean([r.ate_rigid_rmse_m for r in records])),
        "scale_error_mean": float(np.mean([r.scale_error for r in records])),
        "heading_rmse_deg_mean": float(np.mean([r.heading_rmse_deg for r in records])),
        "heading_max_deg_max": float(max(r.heading_max_deg for r in records)),
        "lost_frames": int(sum(r.lost_frames for r in records)),
        "loop_closures": int(sum(r.loop_closures for r in records)),
        "manhattan_frames": int(sum(r.manhattan_frames for r in records)),
        "step_ms_median": float(np.median([r.step_ms_median for r in records])),
    }
    return {
        "seed": cfg.seed,
        "scenes": cfg.scenes,
        "resolution": f"{cfg.width}x{cfg.height}",
        "commit": git_commit(),
        "summary": summary,
        "records": [asdict(r) for r in records],
    }


def format_video_geometry_table(report: dict[str, object]) -> str:
    records = report["records"]
    assert isinstance(records, list)
    head = f"{'video':<30} {'used':>5} {'path m':>6} {'ATE m':>6} {'rigid m':>7} {'scale':>6} {'head rms':>8} {'head max':>8} {'lost':>5} {'loops':>5} {'square':>6} {'ms p50':>6}"
    lines = [head, "-" * len(head)]
    for r in records:
        lines.append(
            f"{r['video'][:30]:<30} {r['frames_used']:>5} {r['path_length_m']:>6.1f} {r['ate_rmse_m']:>6.2f} "
            f"{r['ate_rigid_rmse_m']:>7.2f} {r['scale_error']:>6.3f} {r['heading_rmse_deg']:>8.1f} "
            f"{r['heading_max_deg']:>8.1f} {r['lost_frames']:>5} {r['loop_closures']:>5} {r['manhattan_frames']:>6} {r['step_ms_median']:>6.1f}"
        )
    s = report["summary"]
    assert isinstance(s, dict)
    lines.append("-" * len(head))
    lines.append(
        f"{'mean':<30} {s['frames_used']:>5} {s['path_length_m_mean']:>6.1f} {s['ate_rmse_m_mean']:>6.2f} "
        f"{s['ate_rigid_rmse_m_mean']:>7.2f} {s['scale_error_mean']:>6.3f} {s['heading_rmse_deg_mean']:>8.1f} "
        f"{s['heading_max_deg_max']:>8.1f} {s['lost_frames']:>5} {s['loop_closures']:>5} {s['manhattan_frames']:>6} {s['step_ms_median']:>6.1f}"
    )
    return "\n".join(lines)
