"""The MCP server: a typed lifespan that builds the robot session, the tools and prompts."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import TYPE_CHECKING, Any

from mcp.server.mcpserver import MCPServer

import prompts
import tools
from ranger.context.access import VideoAccess, VideoAdapter
from ranger.context.video import VideoConfig
from ranger.envs.base import Closeable
from ranger.session import RobotSession, SafetyLimits
from server.settings import ServerSettings
from tools._common import AppState

if TYPE_CHECKING:
    from ranger.navigator import Navigator
    from ranger.presets import Preset

log = logging.getLogger("ranger.server")

INSTRUCTIONS = """RANGER drives a robot that finds objects from its camera alone.
Call list_objects first to see what is already mapped (read-only), then find_object to
explore for something new or navigate_to to go to a mapped object or point. Motion calls run
one at a time, report progress and can be cancelled (or call stop). get_value_map shows where
a query is likely to be; get_observation shows the camera view. Given a video of the place
(in a folder the server allows), preview_video learns it first without moving, and later
searches go straight to what it showed."""


def build_session(settings: ServerSettings) -> RobotSession:
    """A navigator from the settings' preset on the built-in simulator, or on the robot at
    settings.robot_url (HTTP robot bridge)."""
    from ranger.viz.rerun_log import RerunLogger, RerunTarget

    preset = settings.nav_preset()
    limits = SafetyLimits(
        settings.max_steps,
        settings.max_motion_calls,
        settings.dry_run,
        confirm_motion=settings.confirm_motion,
    )
    adapter: VideoAdapter | None = None
    if settings.robot_url is not None:
        nav, where = _robot_navigator(settings, preset)
    else:
        nav, where, adapter = _sim_navigator(settings, preset)
    target = RerunTarget.parse(settings.rerun)
    if target.enabled:
        # the subscription keeps the logger alive; rerun flushes it when the process exits
        RerunLogger(target, "ranger-server").attach(nav)
    log.info("robot ready: %s, preset %s, limits %s", where, preset.name, limits)
    videos = VideoAccess(
        settings.video_dirs,
        VideoConfig(max_duration_s=settings.max_video_s),
    )
    return RobotSession(nav, limits, videos, adapter)


def _sim_navigator(settings: ServerSettings, preset: Preset) -> tuple[Navigator, str, VideoAdapter]:
    from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
    from ranger.envs.sim.env import SimEnv, SimWorld
    from ranger.envs.sim.generator import generate_scene
    from ranger.envs.sim.scene_io import load_scene
    from ranger.perception.text_encoder import MiniLMTextEncoder
    from ranger.presets import SimVideoAdapter, build_sim_navigator

    scene = (
        load_scene(settings.scene_file)
        if settings.scene_file is not None
        else generate_scene(SceneConfig(seed=settings.scene_seed, num_rooms=settings.rooms))
    )
    world = SimWorld(scene, SimConfig(camera=CameraConfig(settings.width, settings.height)))
    env = SimEnv(world, seed=settings.start_seed)
    env.reset()
    text = MiniLMTextEncoder()
    nav = build_sim_navigator(preset, env, text, seed=settings.start_seed)
    adapter = SimVideoAdapter(preset, world, text, settings.start_seed)
    return nav, f"simulated scene {scene.name} ({len(scene.rooms)} rooms)", adapter


def _robot_navigator(settings: ServerSettings, preset: Preset) -> tuple[Navigator, str]:
    from ranger.envs.robot.http_env import HttpRobotConfig, HttpRobotEnv, MotionMode
    from ranger.envs.robot.motion import ACTION_PROFILES
    from ranger.envs.robot.rosbridge_env import RosbridgeConfig, RosbridgeEnv, RosTopics
    from ranger.presets import build_robot_navigator

    url = settings.robot_url
    assert url is not None
    robot: HttpRobotEnv | RosbridgeEnv
    profile = ACTION_PROFILES[settings.robot_profile]
    if url.startswith(("ws://", "wss://")):
        topics = RosTopics(
            settings.ros_image_topic,
            settings.ros_image_type,
            settings.ros_depth_topic or None,
            settings.ros_odom_topic or None,
            settings.ros_cmd_vel_topic,
            settings.ros_cmd_vel_type,
        )
        robot = RosbridgeEnv(RosbridgeConfig(url, topics, profile=profile))
    else:
        robot = HttpRobotEnv(
            HttpRobotConfig(url, mode=MotionMode(settings.robot_mode), profile=profile)
        )
    try:
        nav = build_robot_navigator(
            preset, robot, seed=settings.start_seed, step=(profile.forward_m, profile.turn_deg)
        )
    except Exception:
        robot.close()
        raise
    return nav, f"robot at {url}"


def build_server(
    settings: ServerSettings,
    session_factory: Callable[[ServerSettings], RobotSession] = build_session,
) -> MCPServer[AppState]:
    """The server; its lifespan builds the session on start and stops the robot on exit."""

    @asynccontextmanager
    async def lifespan(_: MCPServer[Any]) -> AsyncIterator[AppState]:
        import anyio

        session = await anyio.to_thread.run_sync(session_factory, settings)
        try:
            yield AppState(session, settings.output_dir)
        finally:
            running = session.stop()
            if running is not None:
                log.info("server shutting down: stopping %s", running)
            with anyio.CancelScope(shield=True):
                await anyio.to_thread.run_sync(session.shutdown)
                env = session.navigator.env
                if isinstance(env, Closeable):
                    # after the halt: the robot link, its watchdog and reader threads
                    await anyio.to_thread.run_sync(env.close)
            if running is not None:
                log.info("robot stopped")

    server: MCPServer[AppState] = MCPServer(
        "ranger",
        title="RANGER object navigation",
        instructions=INSTRUCTIONS,
        version="0.1.0",
        lifespan=lifespan,
    )
    tools.register_all(server)
    prompts.register_all(server)
    return server
