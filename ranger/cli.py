"""The `ranger` command line."""

from __future__ import annotations

import json
import math
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ranger.fileio import write_atomic

if TYPE_CHECKING:
    import numpy as np

    from ranger.envs.sim.env import SimWorld
    from ranger.envs.sim.scene import Scene

app = typer.Typer(
    help="RANGER: zero-shot object navigation from a monocular RGB camera.", no_args_is_help=True
)
sim_app = typer.Typer(
    help="The built-in indoor simulator.", no_args_is_help=True, pretty_exceptions_show_locals=False
)
app.add_typer(sim_app, name="sim")
models_app = typer.Typer(
    help="Perception models (GroundingDINO, SAM, CLIP): fetch for offline use."
)
app.add_typer(models_app, name="models")
bench_app = typer.Typer(help="Benchmarks that print tables.")
app.add_typer(bench_app, name="bench")

SeedOpt = Annotated[int, typer.Option(help="Scene seed of the procedural apartment.")]
RoomsOpt = Annotated[
    int | None, typer.Option("--rooms", help="Number of rooms (3-8); default drawn from the seed.")
]
SceneOpt = Annotated[
    Path | None,
    typer.Option(
        "--scene", help="Load a scene file (scene.json or its folder) instead of generating."
    ),
]
WidthOpt = Annotated[int, typer.Option(help="Image width in pixels.")]
HeightOpt = Annotated[int, typer.Option(help="Image height in pixels.")]


@app.callback()
def _main() -> None:
    # numba probes TBB first and warns that this machine's is too old; it then uses OpenMP
    warnings.filterwarnings("ignore", message=".*TBB threading layer.*")


RerunOpt = Annotated[
    str,
    typer.Option(
        help="Rerun recording: off, save:PATH.rrd (eval: save:DIR, one file per episode), "
        "spawn (a local viewer) or connect:ADDR."
    ),
]


def _fail(msg: str) -> typer.Exit:
    typer.secho(f"error: {msg}", err=True, fg=typer.colors.RED)
    return typer.Exit(2)


def _scene(seed: int, rooms: int | None, scene_path: Path | None) -> Scene:
    from ranger.envs.sim.config import SceneConfig
    from ranger.envs.sim.generator import generate_scene
    from ranger.envs.sim.scene_io import SceneFormatError, load_scene

    if scene_path is not None:
        try:
            return load_scene(scene_path)
        except SceneFormatError as e:
            raise _fail(str(e)) from None
    try:
        return generate_scene(SceneConfig(seed=seed, num_rooms=rooms))
    except ValueError as e:
        raise _fail(str(e)) from None


def _world(
    seed: int, rooms: int | None, scene_path: Path | None, width: int = 640, height: int = 480
) -> SimWorld:
    from ranger.envs.sim.config import CameraConfig, SimConfig
    from ranger.envs.sim.env import SimWorld

    try:
        cam = CameraConfig(width, height)
        cam.intrinsics()
    except ValueError as e:
        raise _fail(str(e)) from None
    return SimWorld(_scene(seed, rooms, scene_path), SimConfig(camera=cam))


def _write_png(path: Path, rgb: np.ndarray) -> None:
    from ranger.viz.maps import encode_png

    try:
        png = encode_png(rgb)
    except RuntimeError:
        raise _fail(f"could not encode {path}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, png)


def _write_json(path: Path, doc: object) -> None:
    """Write JSON through a temporary file, so no half-written report is left behind."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(doc, indent=1))
    typer.echo(f"wrote {path}")


def _object_table(world: SimWorld) -> str:
    from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES

    lines = [f"{'id':>4}  {'category':<12} {'room':<12} {'x_m':>6} {'y_m':>6} {'z_m':>5}"]
    rooms = world.scene.rooms
    for o in world.scene.objects:
        if o.category in OBJECTNAV_CATEGORIES:
            room = rooms[o.room_id].type.value if 0 <= o.room_id < len(rooms) else "-"
            x, y, z = o.center
            lines.append(f"{o.id:>4}  {o.category:<12} {room:<12} {x:6.2f} {y:6.2f} {z:5.2f}")
    return "\n".join(lines)


@sim_app.command("render")
def sim_render(
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("view.png"),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
    scene: SceneOpt = None,
    x: Annotated[
        float | None, typer.Option(help="Camera x in meters (default: looking at an object).")
    ] = None,
    y: Annotated[float | None, typer.Option(help="Camera y in meters.")] = None,
    yaw_deg: Annotated[float, typer.Option(help="Heading, degrees CCW from +x.")] = 0.0,
    pitch_deg: Annotated[float, typer.Option(help="Camera pitch, degrees (up positive).")] = 0.0,
    target: Annotated[str, typer.Option(help="Category to look at when no pose is given.")] = "bed",
    width: WidthOpt = 640,
    height: HeightOpt = 480,
) -> None:
    """Write a PNG of one camera view."""
    from ranger.envs.sim.agent import AgentState
    from ranger.envs.sim.views import look_at_object

    world = _world(seed, rooms, scene, width, height)
    if (x is None) != (y is None):
        raise _fail("give both --x and --y, or neither")
    state: AgentState | None
    if x is not None and y is not None:
        state = AgentState(x, y, math.radians(yaw_deg), math.radians(pitch_deg))
    else:
        objs = world.scene.objects_of(target) or tuple(
            o for o in world.scene.objects if not o.is_structure
        )
        state = next((s for o in objs if (s := look_at_object(world, o)) is not None), None)
        if state is None:
            raise _fail(f"no view of a {target} found; give --x/--y")
    _write_png(
        out, world.renderer.render(state.T_world_cam(world.config.agent.camera_height_m)).rgb
    )
    typer.echo(
        f"wrote {out} from x={state.x_m:.2f} y={state.y_m:.2f} yaw={math.degrees(state.yaw_rad):.0f} deg"
    )


@sim_app.command("map")
def sim_map(
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("map.png"),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
    scene: SceneOpt = None,
    px_per_m: Annotated[float, typer.Option(help="Pixels per meter.")] = 40.0,
) -> None:
    """Write a top-down map: rooms, free space, objects."""
    from ranger.envs.sim.topdown import render_topdown

    world = _world(seed, rooms, scene, 64, 48)
    _write_png(out, render_topdown(world.scene, world.navgrid, px_per_m))
    typer.echo(f"wrote {out}")
    typer.echo(_object_table(world))


@sim_app.command("export")
def sim_export(
    out: Annotated[
        Path, typer.Option(help="Folder to write scene.json and scene.ply into.")
    ] = Path("scene"),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
) -> None:
    """Export a generated scene to the on-disk scene format."""
    from ranger.envs.sim.scene_io import save_scene

    path = save_scene(_scene(seed, rooms, None), out)
    typer.echo(f"wrote {path}")


@sim_app.command("episodes")
def sim_episodes(
    out: Annotated[Path, typer.Option(help="JSON file to write.")] = Path("episodes.json"),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
    scene: SceneOpt = None,
    count: Annotated[int, typer.Option(help="Number of episodes.")] = 10,
    episode_seed: Annotated[int, typer.Option(help="Seed of the episode sampler.")] = 0,
) -> None:
    """Generate ObjectNav episodes for a scene."""
    from ranger.envs.sim.episodes import SceneRef, generate_episodes, save_episodes

    if count < 1:
        raise _fail("--count must be >= 1")
    world = _world(seed, rooms, scene, 64, 48)
    ref = SceneRef(path=str(scene)) if scene else SceneRef(seed=seed, num_rooms=rooms)
    try:
        eps = generate_episodes(world, ref, count, episode_seed)
    except ValueError as err:
        raise _fail(str(err)) from None
    save_episodes(out, eps)
    for e in eps:
        typer.echo(
            f"{e.episode_id}  {e.category:<11} start=({e.start_x_m:.2f}, {e.start_y_m:.2f})  geodesic={e.geodesic_distance_m:.2f} m"
        )
    typer.echo(f"wrote {out}")


@sim_app.command("video")
def sim_video(
    out: Annotated[Path, typer.Option(help="MP4 to write (poses go to <name>.poses.json).")] = Path(
        "tour.mp4"
    ),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
    scene: SceneOpt = None,
    width: WidthOpt = 640,
    height: HeightOpt = 480,
    fps: Annotated[float, typer.Option(help="Frames per second.")] = 10.0,
    max_duration_s: Annotated[float, typer.Option(help="Longest tour, seconds.")] = 90.0,
    min_duration_s: Annotated[float, typer.Option(help="Shortest tour, seconds.")] = 30.0,
    camera_height_m: Annotated[
        float | None, typer.Option(help="Camera height of the person filming (default: robot's).")
    ] = None,
    tour_seed: Annotated[int, typer.Option(help="Seed of the tour.")] = 0,
    pitch_deg: Annotated[
        float, typer.Option(help="Camera tilt, degrees (0: level, as preview_video assumes).")
    ] = -8.0,
    pitch_bob_deg: Annotated[float, typer.Option(help="Tilt wobble of the walk, degrees.")] = 2.0,
) -> None:
    """Write a human-like traversal video of a scene with its true camera poses."""
    from ranger.envs.sim.video import TourConfig, plan_tour, write_tour_video

    if not 0 < min_duration_s <= max_duration_s:
        raise _fail("need 0 < --min-duration-s <= --max-duration-s")
    if fps <= 0:
        raise _fail("--fps must be positive")
    world = _world(seed, rooms, scene, width, height)
    cfg = TourConfig(
        fps=fps,
        min_duration_s=min_duration_s,
        max_duration_s=max_duration_s,
        camera_height_m=camera_height_m,
        pitch_deg=pitch_deg,
        pitch_bob_deg=pitch_bob_deg,
        seed=tour_seed,
    )
    poses = plan_tour(world, cfg)

    def progress(i: int, n: int) -> None:
        if i % 50 == 0 or i == n:
            typer.echo(f"  frame {i}/{n}", err=True)

    try:
        js = write_tour_video(world, poses, out, fps, progress)
    except (OSError, ValueError) as err:
        raise _fail(str(err)) from None
    typer.echo(f"wrote {out} ({len(poses)} frames, {len(poses) / fps:.1f} s) and {js}")


@sim_app.command("bench")
def sim_bench(
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the results to this JSON file.")
    ] = None,
    rooms: Annotated[int, typer.Option("--rooms", help="Rooms of the benchmark apartment.")] = 6,
    seeds: Annotated[int, typer.Option(help="Scenes to build.")] = 5,
    renders: Annotated[int, typer.Option(help="Renders per resolution.")] = 40,
) -> None:
    """Measure scene build and render times on this machine."""
    from ranger.envs.sim.bench import run_bench

    res = run_bench(rooms, seeds, renders)
    width = max(len(k) for k in res)
    for k, v in res.items():
        typer.echo(f"{k:<{width}}  {v:.1f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if json_out is not None:
        _write_json(json_out, res)


@app.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the demo's images.")] = Path("out/demo"),
    seed: SeedOpt = 0,
    rooms: RoomsOpt = None,
    query: Annotated[str, typer.Option(help="What to find (free text).")] = "toilet",
    preset: Annotated[str, typer.Option(help="Navigation preset.")] = "privileged",
    max_steps: Annotated[int, typer.Option(help="Step limit (Habitat default 500).")] = 500,
    rerun: RerunOpt = "off",
) -> None:
    """Build an apartment, show what the robot sees, then let it find something."""
    from ranger.envs.base import Action
    from ranger.envs.sim.categories import OBJECTNAV_CATEGORIES
    from ranger.envs.sim.env import SimEnv
    from ranger.envs.sim.episodes import SceneRef, generate_episodes
    from ranger.envs.sim.topdown import render_topdown
    from ranger.envs.sim.views import look_at_object
    from ranger.navigator import StepEvent
    from ranger.perception.text_encoder import MiniLMTextEncoder
    from ranger.presets import build_sim_navigator, get_preset
    from ranger.viz.maps import render_nav_map, render_value_map
    from ranger.viz.rerun_log import RerunLogger, RerunTarget

    try:
        nav_preset = get_preset(preset)
        rerun_target = RerunTarget.parse(rerun)
    except ValueError as err:
        raise _fail(str(err)) from None
    category = query.strip().replace(" ", "_")
    world = _world(seed, rooms, None)
    # a goal category with a reachable object: the start comes from an episode of it, and
    # it is the truth the oracle preset reads
    episode_goal = category in OBJECTNAV_CATEGORIES and world.goal(category).present
    if nav_preset.needs_ground_truth and not episode_goal:
        raise _fail(
            f"preset {preset!r} reads the true distance to the goal, so the query must be one "
            f"of {', '.join(OBJECTNAV_CATEGORIES)} with a reachable object in this scene; "
            f"got {query!r}"
        )
    sc = world.scene
    typer.echo(
        f"scene {sc.name}: {len(sc.rooms)} rooms ({', '.join(r.type.value for r in sc.rooms)}), {len(sc.triangles)} triangles"
    )
    for cat in OBJECTNAV_CATEGORIES:
        objs = sc.objects_of(cat)
        state = next((s for o in objs if (s := look_at_object(world, o)) is not None), None)
        if state is not None:
            _write_png(
                out / f"view_{cat}.png",
                world.renderer.render(state.T_world_cam(world.config.agent.camera_height_m)).rgb,
            )
    typer.echo(_object_table(world))

    env = SimEnv(world, seed=seed)
    if episode_goal:
        ep = generate_episodes(
            world, SceneRef(seed=seed, num_rooms=rooms), 1, seed, categories=(category,)
        )[0]
        from ranger.envs.sim.agent import AgentState

        env.reset(AgentState(ep.start_x_m, ep.start_y_m, ep.start_yaw_rad))
        typer.echo(
            f"\nfind {query!r}: start ({ep.start_x_m:.2f}, {ep.start_y_m:.2f}), shortest path {ep.geodesic_distance_m:.2f} m"
        )
    else:
        env.reset()
        typer.echo(f"\nfind {query!r} from a random start")
    nav = build_sim_navigator(
        nav_preset,
        env,
        MiniLMTextEncoder(),
        seed=seed,
        goal_category=category if episode_goal else None,
    )

    def show(ev: StepEvent) -> None:
        if ev.step % 20 == 0 or ev.action is Action.STOP:
            typer.echo(
                f"  step {ev.step:3d}  {ev.mode:<8} {ev.action.value:<12} at ({ev.pose.x_m:5.2f}, {ev.pose.y_m:5.2f})  -> {ev.target}"
            )

    nav.subscribe(show)
    logger = (
        RerunLogger(rerun_target, f"demo-seed{seed}").attach(nav) if rerun_target.enabled else None
    )
    try:
        res = nav.find(query, max_steps)
    finally:
        if logger is not None:
            logger.close()
    assert nav.grids is not None
    _write_png(
        out / "map.png",
        render_topdown(sc, world.navgrid, trajectory_xy=[(p.x_m, p.y_m) for p in nav.trajectory]),
    )
    _write_png(out / "nav_map.png", render_nav_map(nav.grids, nav.trajectory, list(nav.objects)))
    values = nav.goal_values()
    if values is not None:
        _write_png(out / "value_map.png", render_value_map(nav.grids, values, nav.trajectory))
    where = f" at {tuple(round(v, 2) for v in res.object.position)}" if res.object else ""
    typer.echo(
        f"result: found={res.found} ({res.reason.value}) {res.object.label if res.object else ''}{where}, {res.steps} steps, {res.path_length_m:.1f} m walked"
    )
    truth = env.privileged.state
    if category in OBJECTNAV_CATEGORIES:
        d = world.geodesic_to_goal(category, truth.x_m, truth.y_m)
        ok = res.found and d < 0.1
        typer.echo(
            f"ground truth: {d:.2f} m from the nearest {category} view point -> {'SUCCESS' if ok else 'failure'}"
        )
    typer.echo(
        f"images in {out}/ (view_<category>.png, map.png with the path, nav_map.png, value_map.png)"
    )


@app.command("eval")
def eval_cmd(
    preset: Annotated[
        str,
        typer.Option(
            help="Preset: privileged, privileged-nearest-frontier, privileged-oracle-frontier (an upper bound), random, rgb, rgb-nearest-frontier, rgb-no-floor-scan, rgb-dead-reckoning, paper, paper-rgb."
        ),
    ] = "privileged",
    scenes: Annotated[int, typer.Option(help="Scenes (seeds seed .. seed + scenes - 1).")] = 10,
    offline: Annotated[
        bool, typer.Option(help="Model presets: local folders and the hub cache only, no network.")
    ] = False,
    device: Annotated[str, typer.Option(help="Model presets: auto, cpu or cuda.")] = "auto",
    episodes_per_scene: Annotated[int, typer.Option(help="Episodes per scene.")] = 5,
    seed: Annotated[int, typer.Option(help="First scene seed and the episode seed.")] = 0,
    max_steps: Annotated[
        int, typer.Option(help="Step limit per episode (paper: 300, Habitat: 500).")
    ] = 300,
    width: WidthOpt = 640,
    height: HeightOpt = 480,
    json_out: Annotated[
        Path | None,
        typer.Option("--json", help="Write the report (with one record per episode) here."),
    ] = None,
    rerun: RerunOpt = "off",
    context_video: Annotated[
        Path | None,
        typer.Option(
            "--context-video",
            help="Contextual-video episode set: starts near the end of each scene's tour "
            "video (rendered into / read from this folder), each episode run without and "
            "with the video; episodes-per-scene is the starts per scene.",
        ),
    ] = None,
) -> None:
    """Run a preset on a seeded ObjectNav episode set and print SR, SPL, SoftSPL, DTG, collisions, timings."""
    from tqdm import tqdm

    from ranger.eval.runner import EpisodeRecord, EvalConfig, format_table, run_eval
    from ranger.perception.models.loading import ModelNotAvailableError
    from ranger.presets import configure_models, get_preset

    try:
        from ranger.viz.rerun_log import RerunTarget

        cfg = EvalConfig(
            configure_models(get_preset(preset), offline=offline, device=device),
            scenes,
            episodes_per_scene,
            seed,
            max_steps,
            width,
            height,
            RerunTarget.parse(rerun),
        )
        runs = 2 if context_video is not None else 1
        bar = tqdm(
            total=runs * scenes * episodes_per_scene, desc=preset, unit="ep", file=sys.stderr
        )

        def progress(rec: EpisodeRecord, done: int, total: int) -> None:
            bar.update(1)
            bar.set_postfix(sr=f"{rec.success:.0f}", last=rec.category)

        if context_video is not None:
            from ranger.eval.context import ContextEvalConfig, run_context_eval

            reports = list(run_context_eval(ContextEvalConfig(cfg, context_video), progress))
        else:
            reports = [run_eval(cfg, progress)]
        bar.close()
    except (ValueError, ModelNotAvailableError) as err:
        raise _fail(str(err)) from None
    typer.echo(format_table(reports))
    report = reports[-1]
    ctx = report.get("context")
    if isinstance(ctx, dict):
        typer.echo(
            f"videos: {ctx['videos']} ({ctx['video_minutes']:.1f} min), preview "
            f"{ctx['preview_s_per_video_minute']:.1f} s per minute of video, "
            f"{ctx['frames_used']} of {ctx['frames_read']} frames used; attached in "
            f"{100 * ctx['attach_rate']:.0f}% of episodes"
            + (
                f" (mean step {ctx['attach_step_mean']:.0f})"
                if ctx["attach_step_mean"] is not None
                else ""
            )
        )
    typer.echo(f"perception: {report['perception']}; metrics from simulator ground truth")
    if json_out is not None:
        _write_json(json_out, reports[0] if len(reports) == 1 else {"runs": reports})


@models_app.command("fetch")
def models_fetch(
    preset: Annotated[
        list[str] | None,
        typer.Option(
            help="Model perception preset whose models to fetch (repeatable); default paper."
        ),
    ] = None,
    model: Annotated[
        list[str] | None, typer.Option(help="Another hub id or local folder to fetch / check.")
    ] = None,
    cache_dir: Annotated[
        Path | None, typer.Option(help="Hub cache folder (default: huggingface_hub's, HF_HOME).")
    ] = None,
) -> None:
    """Download the configured models into the Hugging Face cache so that offline mode
    (RuntimeConfig.offline, --offline) finds them; local folders are checked instead."""
    from ranger.perception.models.config import MODEL_PERCEPTION_PRESETS
    from ranger.perception.models.loading import ModelNotAvailableError, fetch

    names = preset or ([] if model else ["paper"])
    refs: list[str] = []
    for name in names:
        if name not in MODEL_PERCEPTION_PRESETS:
            raise _fail(
                f"unknown model perception preset {name!r}; known: {', '.join(MODEL_PERCEPTION_PRESETS)}"
            )
        refs += MODEL_PERCEPTION_PRESETS[name].model_refs()
    refs += model or []
    for ref in dict.fromkeys(refs):
        try:
            path = fetch(ref, str(cache_dir) if cache_dir else None)
        except ModelNotAvailableError as err:
            raise _fail(str(err)) from None
        except Exception as err:  # network or hub errors: name the model, keep going no further
            raise _fail(f"could not fetch {ref!r}: {err}") from None
        typer.echo(f"{ref} -> {path}")


@bench_app.command("perception")
def bench_perception(
    repeats: Annotated[int, typer.Option(help="Timed runs per stage (after one warm-up).")] = 3,
    regions: Annotated[int, typer.Option(help="Boxes segmented and embedded per keyframe.")] = 8,
    sam_vit_b: Annotated[bool, typer.Option(help="Also time SAM ViT-B (slow on a CPU).")] = True,
    owlv2: Annotated[
        bool, typer.Option(help="Also time OWLv2-base (the detector ablation).")
    ] = True,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the timings to this JSON file.")
    ] = None,
) -> None:
    """Time GroundingDINO, OWLv2, SlimSAM, SAM ViT-B, CLIP and the whole keyframe pipeline at
    640x480 with random weights at the published sizes (device chosen automatically)."""
    from dataclasses import asdict

    from ranger.perception.models.bench import format_perception_table, run_perception_bench

    if repeats < 1 or regions < 1:
        raise _fail("repeats and regions must be >= 1")
    rows = run_perception_bench(repeats, regions, sam_vit_b, owlv2)
    typer.echo(format_perception_table(rows))
    typer.echo("weights are random (architecture timing only); frame: a simulator view")
    if json_out is not None:
        _write_json(json_out, [asdict(r) for r in rows])


@bench_app.command("http-bridge")
def bench_http_bridge(
    scene_seed: Annotated[int, typer.Option(help="Scene of the episode.")] = 0,
    max_steps: Annotated[int, typer.Option(help="Step limit of the episode.")] = 100,
    width: WidthOpt = 640,
    height: HeightOpt = 480,
) -> None:
    """Loop rate of one episode over the HTTP robot bridge on 127.0.0.1 against the same
    episode in-process."""
    from ranger.envs.robot.bench import format_http_table, run_http_bench

    if max_steps < 1:
        raise _fail("max_steps must be >= 1")
    typer.echo(format_http_table(run_http_bench(scene_seed, max_steps, width, height)))


@bench_app.command("geometry")
def bench_geometry(
    scenes: Annotated[int, typer.Option(help="Scenes (seeds seed .. seed + scenes - 1).")] = 3,
    episodes_per_scene: Annotated[int, typer.Option(help="Episodes per scene.")] = 2,
    seed: Annotated[int, typer.Option(help="First scene seed and the episode seed.")] = 0,
    max_steps: Annotated[int, typer.Option(help="Step limit per episode.")] = 300,
    width: WidthOpt = 640,
    height: HeightOpt = 480,
    query: Annotated[
        str | None,
        typer.Option(
            help="What the driver looks for (default: the episode's category); one the scenes lack, e.g. 'fire extinguisher', makes every run last max_steps."
        ),
    ] = None,
    json_out: Annotated[
        Path | None,
        typer.Option("--json", help="Write the report (with per-episode records) here."),
    ] = None,
    videos: Annotated[
        Path | None,
        typer.Option(
            help="Instead of driven episodes, track each scene's tour video (the contextual eval's; rendered into this folder when missing) with no commanded motion, as a preview does."
        ),
    ] = None,
) -> None:
    """RGB-only tracking against dead reckoning on trajectories driven by the privileged
    navigator (actuation noise on): ATE after a similarity alignment, scale error, depth
    abs-rel error, tracking losses, relocalisations and loop closures. With --videos: the
    SLAM on tour videos against their recorded poses (ATE, scale and heading errors)."""
    from tqdm import tqdm

    if videos is not None:
        from ranger.eval.video_geometry import (
            VideoBenchConfig,
            format_video_geometry_table,
            run_video_geometry_bench,
        )

        _bench_report(
            tqdm(total=scenes, desc="tour videos", unit="video", file=sys.stderr),
            lambda tick: run_video_geometry_bench(
                VideoBenchConfig(videos, scenes, seed, width, height), tick
            ),
            format_video_geometry_table,
            "ground truth: the tours' recorded poses; the SLAM only sees the video's frames",
            json_out,
        )
        return
    from ranger.eval.geometry_bench import (
        GeometryBenchConfig,
        format_geometry_table,
        run_geometry_bench,
    )

    cfg = GeometryBenchConfig(scenes, episodes_per_scene, seed, max_steps, width, height, query)
    _bench_report(
        tqdm(total=scenes * episodes_per_scene, desc="geometry", unit="ep", file=sys.stderr),
        lambda tick: run_geometry_bench(cfg, tick),
        format_geometry_table,
        "ground truth: the simulator's poses and depth; the backends only see RGB + actions",
        json_out,
    )


def _bench_report(
    bar: Any,
    run: Callable[[Callable[[int, int], None]], dict[str, object]],
    table: Callable[[dict[str, object]], str],
    footer: str,
    json_out: Path | None,
) -> None:
    """Run a benchmark with a progress bar (one tick per unit done), print its table and
    footer, and write its report when asked; a ValueError is a clean CLI error."""
    try:
        report = run(lambda done, total: bar.update(1))
    except ValueError as err:
        raise _fail(str(err)) from None
    finally:
        bar.close()
    typer.echo(table(report))
    typer.echo(footer)
    if json_out is not None:
        _write_json(json_out, report)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    main()
