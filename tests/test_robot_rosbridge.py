"""The rosbridge environment against a fake rosbridge server on loopback (frames it
publishes come from the simulator): finding an object directly and through the MCP
server, stamped twists and raw images, a dropped connection, frames of the wrong size.
Perception is the bridged simulator's semantic sensor, geometry the depth and odometry
topics (see test_robot_http.py for why)."""

from __future__ import annotations

import asyncio
import re
import time
from collections.abc import Iterator

import pytest
from mcp import Client

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action
from ranger.envs.robot.http_env import RobotConnectionError, RobotFrameError
from ranger.envs.robot.motion import ActionProfile, MotionLimits
from ranger.envs.robot.rosbridge_env import RosbridgeConfig, RosbridgeEnv, RosTopics
from ranger.envs.robot.sim_bridge import free_loopback_port
from ranger.navigator import StopReason
from ranger.perception.sim_sensor import SimPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_robot_navigator, get_preset
from ranger.session import RobotSession
from server.app import build_server, build_session
from server.settings import ServerSettings
from tests.fake_rosbridge import FakeRosbridge
from tests.helpers import bridged_sim, robot_model_settings

# fast steps so that an episode takes seconds: 0.1 s a move or a turn
FAST = ActionProfile(forward_m=0.25, turn_deg=30.0, linear_m_s=2.5, angular_rad_s=5.236)
FAST_LIMITS = MotionLimits(max_linear_m_s=3.0, max_angular_rad_s=6.0)


@pytest.fixture()
def fake(small_scene) -> Iterator[FakeRosbridge]:  # type: ignore[no-untyped-def]
    f = FakeRosbridge(bridged_sim(small_scene), free_loopback_port())
    f.start()
    yield f
    f.stop()


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


def _env(fake: FakeRosbridge, **kw: object) -> RosbridgeEnv:
    cfg = RosbridgeConfig(
        fake.url,
        intrinsics=fake.env.intrinsics,
        camera_height_m=fake.env.camera_height_m,
        profile=FAST,
        limits=FAST_LIMITS,
        settle_s=0.05,  # the fake publishes the new state as soon as the step is done
        throttle_ms=0,
        **kw,  # type: ignore[arg-type]
    )
    return RosbridgeEnv(cfg)


def _navigator(env: RosbridgeEnv, fake: FakeRosbridge, text: MiniLMTextEncoder):  # type: ignore[no-untyped-def]
    perception = SimPerceptionConfig().setup(fake.env.privileged, text)
    return build_robot_navigator(get_preset("privileged"), env, perception)


def test_finds_an_object_over_rosbridge(fake: FakeRosbridge, text: MiniLMTextEncoder) -> None:
    env = _env(fake)
    try:
        nav = _navigator(env, fake, text)
        res = nav.find("bed", max_steps=150)
        assert res.found and res.reason == StopReason.REACHED
        st = fake.env.privileged.state
        assert fake.env.world.geodesic_to_goal("bed", st.x_m, st.y_m) < 0.1
        assert fake.advertised == {"/cmd_vel": "geometry_msgs/Twist"}
        assert "/odom" in fake.subscriptions and "/camera/depth/image_raw" in fake.subscriptions
    finally:
        env.close()


def test_stamped_twists_raw_images_and_bad_sizes(fake: FakeRosbridge) -> None:
    topics = RosTopics(
        image="/camera/image_raw",
        image_type="sensor_msgs/Image",
        cmd_vel_type="geometry_msgs/TwistStamped",
    )
    env = _env(fake, topics=topics)
    try:
        f0 = env.observe()
        assert f0.rgb.shape == (240, 320, 3)
        x0 = fake.env.privileged.state.x_m, fake.env.privileged.state.y_m
        env.act(Action.MOVE_FORWARD)
        f1 = env.observe()
        assert f1.index == f0.index + 1
        assert (fake.env.privileged.state.x_m, fake.env.privileged.state.y_m) != x0
        assert all("header" in m and "twist" in m for m in fake.twists)
        assert fake.zero_twists >= 1  # every command ends with a zero twist
        depth, T = env.depth_and_pose(f1)
        assert depth.shape == (240, 320) and abs(T[0, 3] - fake.env.privileged.state.x_m) < 1e-6
    finally:
        env.close()
    wrong = CameraIntrinsics.from_hfov(640, 480, 79.0)
    env = RosbridgeEnv(
        RosbridgeConfig(fake.url, intrinsics=wrong, profile=FAST, limits=FAST_LIMITS)
    )
    try:
        with pytest.raises(RobotFrameError, match="is 320x240, the camera is 640x480"):
            env.observe()
    finally:
        env.close()
    with pytest.raises(ValueError, match="image_type must be one of"):
        RosTopics(image_type="sensor_msgs/PointCloud2")
    with pytest.raises(RobotConnectionError, match=re.escape("no rosbridge at ws://127.0.0.1:1")):
        RosbridgeEnv(RosbridgeConfig("ws://127.0.0.1:1", connect_timeout_s=1.0))


def test_a_dropped_connection_fails_clearly(fake: FakeRosbridge) -> None:
    env = _env(fake, frame_timeout_s=1.0)
    try:
        env.observe()
        fake.stop()
        time.sleep(0.3)
        with pytest.raises(RobotConnectionError, match=re.escape(f"rosbridge at {fake.url}")):
            env.act(Action.TURN_LEFT)
            env.observe()
    finally:
        env.close()


def test_mcp_server_finds_an_object_over_rosbridge(
    fake: FakeRosbridge, text: MiniLMTextEncoder
) -> None:
    env = _env(fake)
    session = RobotSession(_navigator(env, fake, text))

    async def scenario() -> None:
        async with Client(build_server(ServerSettings(output_dir=None), lambda _: session)) as c:
            r = await c.call_tool("find_object", {"query": "bed", "max_steps": 150})
            assert not r.is_error, r.content
            assert r.structured_content is not None and r.structured_content["found"]

    asyncio.run(scenario())
    assert env.zero_twists_sent >= 1  # halted at the end of the call
    env.close()


def test_server_settings_drive_a_robot_over_rosbridge(fake: FakeRosbridge, tiny_models) -> None:  # type: ignore[no-untyped-def]
    """Regression: ranger-mcp --robot-url ws://HOST:9090, the documented way to reach a ROS 2
    robot, was refused by the settings ("robot_url must start with http:// or https://"),
    so the server's rosbridge branch could not be reached."""
    with pytest.raises(ValueError, match=r"http:// or https:// .* or ws:// or wss://"):
        ServerSettings(robot_url="tcp://127.0.0.1:9090")
    settings = robot_model_settings(fake.url, tiny_models)
    assert fake.url.startswith("ws://")
    session = build_session(settings)
    env = session.navigator.env
    assert isinstance(env, RosbridgeEnv)

    async def scenario() -> None:
        async with Client(build_server(settings, lambda _: session)) as c:
            r = await c.call_tool("find_object", {"query": "bed", "max_steps": 2})
            assert not r.is_error, r.content
            assert r.structured_content is not None and r.structured_content["steps"] <= 2

    asyncio.run(scenario())
    assert env.zero_twists_sent >= 1  # the robot was halted when the call ended
