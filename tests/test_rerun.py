"""Rerun recordings: target parsing, an episode recorded to .rrd and read back with rerun's
own chunk reader, and evaluation writing one recording per episode with ground truth."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.eval.runner import EvalConfig, run_eval
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_sim_navigator, get_preset
from ranger.viz.rerun_log import RerunLogger, RerunMode, RerunTarget


def _read(path: Path) -> dict[str, list[int]]:
    """Entity path -> the `step` values logged to it (static entities: empty list)."""
    steps: dict[str, list[int]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        steps[chunk.entity_path] += (
            batch.column(names.index("step")).to_pylist() if "step" in names else []
        )
    return steps


def test_target_parsing() -> None:
    assert RerunTarget.parse("off") == RerunTarget()
    assert RerunTarget.parse("save:out/a.rrd") == RerunTarget(RerunMode.SAVE, "out/a.rrd")
    assert RerunTarget.parse("spawn").mode == RerunMode.SPAWN
    assert RerunTarget.parse("connect:rerun+http://127.0.0.1:9876/proxy").where.endswith("proxy")
    for bad, msg in (
        ("save:", "needs a path"),
        ("spawn:x", "takes no argument"),
        ("web", "expected"),
    ):
        with pytest.raises(ValueError, match=msg):
            RerunTarget.parse(bad)
    per_ep = RerunTarget.parse("save:out/runs").for_episode("ep-1")
    assert per_ep.where == str(Path("out/runs/ep-1.rrd"))
    assert RerunTarget.parse("save:out/x.rrd").for_episode("e").where == str(Path("out/e.rrd"))


def test_episode_recording_reads_back(small_world: SimWorld, tmp_path: Path) -> None:
    world = SimWorld(small_world.scene, SimConfig(camera=CameraConfig(320, 240)))
    env = SimEnv(world, seed=0)
    env.reset()
    nav = build_sim_navigator(get_preset("privileged"), env, MiniLMTextEncoder())
    path = tmp_path / "ep.rrd"
    logger = RerunLogger(RerunTarget(RerunMode.SAVE, str(path)), "test-episode").attach(nav)
    res = nav.find("bed", 25)
    logger.close()
    assert len(logger.step_ms) == res.steps
    steps = _read(path)
    expected = {
        "/world/robot/camera",
        "/world/trajectory",
        "/world/goal",
        "/world/objects",
        "/world/keyframes/0",
        "/world/keyframe_points/0",
        "/maps/nav",
        "/maps/value",
        "/status",
    }
    assert expected <= set(steps), sorted(steps)
    # one status line and one camera image per step, on the step timeline
    assert sorted(steps["/status"]) == list(range(1, res.steps + 1))
    assert len(steps["/world/robot/camera"]) == 2 * res.steps  # pose + pinhole, image
    kf = [p for p in steps if p.startswith("/world/keyframes/")]
    assert len(kf) == len(nav.memory)
    assert not any(p.startswith("/ground_truth") for p in steps)  # only evaluation logs truth
    # the maps are logged every map_every steps and on stop
    every = logger.config.map_every
    want = {s for s in range(1, res.steps + 1) if s % every == 0} | (
        {res.steps} if res.found else set()
    )
    assert set(steps["/maps/nav"]) == want


def test_eval_writes_one_recording_per_episode_with_ground_truth(tmp_path: Path) -> None:
    cfg = EvalConfig(
        "privileged",
        scenes=1,
        episodes_per_scene=2,
        seed=5,
        max_steps=15,
        width=160,
        height=120,
        rerun=RerunTarget(RerunMode.SAVE, str(tmp_path / "rec")),
    )
    report = run_eval(cfg)
    files = sorted((tmp_path / "rec").glob("*.rrd"))
    ids = sorted(r["episode_id"] for r in report["records"])  # type: ignore[union-attr]
    assert [f.stem for f in files] == ids
    steps = _read(files[0])
    assert {"/ground_truth/trajectory", "/ground_truth/targets", "/status"} <= set(steps)
    assert report["rerun"] == "save" and report["rerun_ms_median"] is not None
