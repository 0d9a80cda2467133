"""Traversal videos and the command line."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from ranger.cli import app
from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.video import TourConfig, plan_tour, write_tour_video
from ranger.eval.context import scene_tour_video


def test_tour_visits_rooms_smoothly(small_world) -> None:  # type: ignore[no-untyped-def]
    cfg = TourConfig(min_duration_s=30, max_duration_s=90)
    poses = plan_tour(small_world, cfg)
    assert 30 * cfg.fps <= len(poses) <= 90 * cfg.fps
    visited = {r.id for p in poses for r in small_world.scene.rooms if r.contains(p.x_m, p.y_m)}
    assert len(visited) == len(small_world.scene.rooms)
    for a, b in itertools.pairwise(poses):
        assert math.hypot(b.x_m - a.x_m, b.y_m - a.y_m) <= cfg.speed_m_s / cfg.fps + 1e-6
        dyaw = abs((b.yaw_rad - a.yaw_rad + math.pi) % (2 * math.pi) - math.pi)
        assert dyaw <= math.radians(cfg.turn_rate_deg_s) / cfg.fps + 1e-6
        assert small_world.navgrid.is_navigable(b.x_m, b.y_m)
    assert plan_tour(small_world, cfg) == poses


def test_video_file_and_poses(small_world, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    poses = plan_tour(small_world, TourConfig(min_duration_s=1, max_duration_s=2))
    js = write_tour_video(small_world, poses, tmp_path / "tour.mp4", fps=10)
    cap = cv2.VideoCapture(str(tmp_path / "tour.mp4"))
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        assert frame.shape == (120, 160, 3)
        n += 1
    assert n == len(poses) == 20
    doc = json.loads(js.read_text())
    assert len(doc["frames"]) == n and doc["intrinsics"]["width"] == 160
    T0 = np.array(doc["frames"][0]["T_world_cam"]).reshape(4, 4)
    assert np.allclose(T0, poses[0].T_world_cam(), atol=1e-5)
    with pytest.raises(ValueError, match="must end in"):
        write_tour_video(small_world, poses, tmp_path / "tour.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tour.mp4", "tour.poses.json"]


def test_cli_commands(tmp_path: Path) -> None:
    r = CliRunner()
    res = r.invoke(
        app,
        [
            "sim",
            "render",
            "--seed",
            "1",
            "--rooms",
            "4",
            "--width",
            "80",
            "--height",
            "60",
            "--target",
            "toilet",
            "--out",
            str(tmp_path / "v.png"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert cv2.imread(str(tmp_path / "v.png")).shape == (60, 80, 3)
    res = r.invoke(
        app, ["sim", "map", "--seed", "1", "--rooms", "4", "--out", str(tmp_path / "m.png")]
    )
    assert res.exit_code == 0 and "toilet" in res.output
    res = r.invoke(
        app, ["sim", "export", "--seed", "1", "--rooms", "4", "--out", str(tmp_path / "scene")]
    )
    assert res.exit_code == 0 and (tmp_path / "scene" / "scene.json").is_file()
    res = r.invoke(
        app,
        [
            "sim",
            "episodes",
            "--scene",
            str(tmp_path / "scene"),
            "--count",
            "3",
            "--out",
            str(tmp_path / "e.json"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert len(json.loads((tmp_path / "e.json").read_text())["episodes"]) == 3
    # bad input: clear message, non-zero exit, nothing written
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "scene.json").write_text("[]")
    res = r.invoke(
        app, ["sim", "map", "--scene", str(tmp_path / "bad"), "--out", str(tmp_path / "never.png")]
    )
    assert res.exit_code == 2 and "top level must be an object" in res.output
    assert not (tmp_path / "never.png").exists()
    res = r.invoke(app, ["sim", "render", "--rooms", "12"])
    assert res.exit_code == 2 and "num_rooms" in res.output
    res = r.invoke(app, ["sim", "render", "--x", "1.0"])
    assert res.exit_code == 2 and "both --x and --y" in res.output


def test_cli_eval_and_demo(tmp_path: Path) -> None:
    r = CliRunner()
    out = tmp_path / "eval.json"
    res = r.invoke(
        app,
        [
            "eval",
            "--preset",
            "random",
            "--scenes",
            "1",
            "--episodes-per-scene",
            "2",
            "--max-steps",
            "5",
            "--width",
            "80",
            "--height",
            "60",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["episodes"] == 2 and doc["preset"] == "random" and "SR" in res.output
    res = r.invoke(app, ["eval", "--preset", "nope"])
    assert res.exit_code == 2 and "unknown preset 'nope'" in res.output
    # the oracle bound needs a goal category to read the truth of; nothing is written
    res = r.invoke(
        app,
        [
            "demo",
            "--preset",
            "privileged-oracle-frontier",
            "--query",
            "somewhere to sit",
            "--out",
            str(tmp_path / "oracle"),
        ],
    )
    assert res.exit_code == 2 and "must be one of" in res.output, res.output
    assert not (tmp_path / "oracle").exists()
    res = r.invoke(
        app,
        [
            "demo",
            "--seed",
            "1",
            "--rooms",
            "4",
            "--max-steps",
            "3",
            "--out",
            str(tmp_path / "demo"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "result:" in res.output and "ground truth:" in res.output
    for name in ("map.png", "nav_map.png", "value_map.png", "view_toilet.png"):
        assert (tmp_path / "demo" / name).is_file(), name


def test_models_fetch_checks_folders_and_names_what_is_missing(tmp_path: Path, tiny_models) -> None:  # type: ignore[no-untyped-def]
    runner = CliRunner()
    ok = runner.invoke(app, ["models", "fetch", "--model", str(tiny_models["clip"])])
    assert ok.exit_code == 0 and f"-> {tiny_models['clip']}" in ok.output
    bad = runner.invoke(app, ["models", "fetch", "--model", str(tmp_path / "nope")])
    assert bad.exit_code == 2 and "has no config.json" in bad.output
    assert runner.invoke(app, ["models", "fetch", "--preset", "nope"]).exit_code == 2


def test_eval_of_a_model_preset_offline_without_weights(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    res = CliRunner().invoke(
        app,
        ["eval", "--preset", "paper", "--offline", "--scenes", "1", "--episodes-per-scene", "1"],
    )
    assert res.exit_code == 2
    assert "offline mode is on" in res.output and "ranger models fetch --preset paper" in res.output


def test_cached_tour_videos_are_kept_apart_by_picture_size(small_scene, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Regression: a tour video rendered at one size was reused at another (the name held
    only the scene and the frame count), and the SLAM then refused its frames."""
    tour = TourConfig(look_around=False, min_duration_s=1.0, max_duration_s=1.0)
    sizes = []
    for w, h in ((80, 60), (160, 120)):
        world = SimWorld(small_scene, SimConfig(camera=CameraConfig(w, h)))
        path, poses = scene_tour_video(world, tour, tmp_path)
        cap = cv2.VideoCapture(str(path))
        ok, bgr = cap.read()
        cap.release()
        assert ok and bgr.shape[:2] == (h, w) and poses
        sizes.append(path.name)
    assert sizes[0] != sizes[1] and len(list(tmp_path.glob("*.mp4"))) == 2


def test_bench_geometry_on_videos_rejects_bad_input_cleanly(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        app,
        [
            "bench",
            "geometry",
            "--videos",
            str(tmp_path),
            "--scenes",
            "0",
            "--json",
            str(tmp_path / "r.json"),
        ],
    )
    assert res.exit_code == 2 and "scenes must be >= 1" in res.output
    assert not (tmp_path / "r.json").exists() and not list(tmp_path.glob("*.mp4"))
