"""The HTTP robot bridge on 127.0.0.1: the reference bridge serving the simulator, the httpx
client environment, faults (bridge gone mid-call, slow frames, bad frames), the watchdog,
and an MCP server finding an object through it.

Perception in the end-to-end tests is the simulator's semantic sensor of the bridged
simulator (the RGB-only path and real weights are not available here); geometry is the
robot's depth and odometry as served by the bridge, not the privileged interface."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from mcp import Client

from ranger.envs.base import Action
from ranger.envs.robot.http_env import (
    HttpRobotConfig,
    HttpRobotEnv,
    MotionMode,
    RobotConnectionError,
    RobotFrameError,
)
from ranger.envs.robot.motion import ActionProfile, MotionLimits
from ranger.envs.robot.protocol import encode_image
from ranger.envs.robot.sim_bridge import LoopbackServer, SimBridge
from ranger.envs.sim.env import SimEnv
from ranger.navigator import StopReason
from ranger.perception.sim_sensor import SimPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_robot_navigator, get_preset
from ranger.session import RobotSession
from server.app import build_server, build_session
from server.settings import ServerSettings
from tests.helpers import bridged_sim, robot_model_settings


class Faults:
    """ASGI wrapper that can make /v1/frame slow, tiny or garbage, or /v1/action hang."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self.mode: str | None = None

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] == "http" and scope["path"] == "/v1/action" and self.mode == "hang":
            await asyncio.sleep(1.0)  # a command that hangs (the robot stops answering)
        if (
            scope["type"] == "http"
            and scope["path"] == "/v1/frame"
            and self.mode in ("slow", "small", "garbage")
        ):
            if self.mode == "slow":
                await asyncio.sleep(1.0)
            else:
                body = (
                    encode_image(np.zeros((24, 32, 3), np.uint8))
                    if self.mode == "small"
                    else b"not an image"
                )
                headers = [(b"content-type", b"image/jpeg"), (b"x-frame-index", b"0")]
                await send({"type": "http.response.start", "status": 200, "headers": headers})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)


class BridgeServer(LoopbackServer):
    """The reference bridge with fault injection in front of it."""

    def __init__(self, bridge: SimBridge) -> None:
        self.bridge = bridge
        self.faults = Faults(bridge.app())
        super().__init__(self.faults)


@pytest.fixture()
def bridge(small_scene) -> Iterator[BridgeServer]:  # type: ignore[no-untyped-def]
    srv = BridgeServer(SimBridge(bridged_sim(small_scene)))
    srv.start()
    yield srv
    srv.stop()


def _client(url: str, **kw: Any) -> HttpRobotEnv:
    return HttpRobotEnv(HttpRobotConfig(url, **kw))


def _navigator(env: HttpRobotEnv, sim: SimEnv, text: MiniLMTextEncoder):  # type: ignore[no-untyped-def]
    preset = get_preset("privileged")
    perception = SimPerceptionConfig().setup(sim.privileged, text)
    return build_robot_navigator(preset, env, perception)


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


def test_client_reads_frames_depth_and_odometry(bridge: BridgeServer) -> None:
    env = _client(bridge.url)
    try:
        assert env.info.depth and env.info.odometry and env.intrinsics is not None
        f = env.observe()
        assert f.rgb.shape == (240, 320, 3) and f.index == 0
        depth, T = env.depth_and_pose(f)
        truth = bridge.bridge.env.privileged
        assert np.allclose(T, truth.T_world_cam)
        ok = np.isfinite(depth)
        assert ok.mean() > 0.5
        assert np.allclose(depth[ok], truth.render().depth_m[ok], atol=0.001)  # millimetres
        x0 = truth.state.x_m, truth.state.y_m
        env.act(Action.MOVE_FORWARD)
        assert env.observe().index == 1 and (truth.state.x_m, truth.state.y_m) != x0
        # a stale frame is refused by the bridge, not answered with a newer pose
        with pytest.raises(RobotConnectionError, match="HTTP 409 frame 0 is gone"):
            env.depth_and_pose(f)
    finally:
        env.close()


def test_velocity_mode_and_caps(bridge: BridgeServer) -> None:
    with pytest.raises(ValueError, match="over the cap"):
        HttpRobotConfig(bridge.url, mode=MotionMode.VELOCITY, profile=ActionProfile(linear_m_s=2.0))
    with pytest.raises(ValueError, match="over the cap"):
        MotionLimits().check(0.1, 0.0, 10.0)
    env = _client(bridge.url, mode=MotionMode.VELOCITY)
    try:
        truth = bridge.bridge.env.privileged
        yaw = truth.state.yaw_rad
        env.act(Action.TURN_LEFT)  # 30 degrees at 0.5 rad/s: one simulator turn
        turned = (truth.state.yaw_rad - yaw + np.pi) % (2 * np.pi) - np.pi
        assert abs(turned - np.radians(30)) < 0.2
        assert truth.frame_index == 1
    finally:
        env.close()


def test_bad_frames_and_slow_frames_fail_clearly(bridge: BridgeServer) -> None:
    env = _client(bridge.url, read_timeout_s=0.3, read_retries=1, backoff_s=0.01)
    try:
        bridge.faults.mode = "small"
        with pytest.raises(RobotFrameError, match="is 32x24, the robot announced a 320x240"):
            env.observe()
        bridge.faults.mode = "garbage"
        with pytest.raises(RobotFrameError, match="not a JPEG or PNG"):
            env.observe()
        bridge.faults.mode = "slow"
        t0 = time.monotonic()
        with pytest.raises(
            RobotConnectionError, match=r"did not answer GET /v1/frame after 2 tries \(timed out"
        ):
            env.observe()
        assert time.monotonic() - t0 < 2.5
        bridge.faults.mode = None
        assert env.observe().rgb.shape == (240, 320, 3)
    finally:
        env.close()


def test_watchdog_stops_a_stalled_robot(bridge: BridgeServer) -> None:
    env = _client(bridge.url, watchdog_s=0.3)
    try:
        before = bridge.bridge.stops
        bridge.faults.mode = "hang"
        env.act(Action.TURN_LEFT)  # answers after 1 s; the watchdog sends stop at 0.3 s
        assert env.watchdog.trips == 1 and bridge.bridge.stops == before + 1
        # a robot at rest between commands (slow perception) does not trip it
        bridge.faults.mode = None
        env.act(Action.TURN_LEFT)
        time.sleep(0.6)
        assert env.watchdog.trips == 1 and not env.watchdog.armed
    finally:
        env.close()


def test_navigator_finds_an_object_over_http(bridge: BridgeServer, text: MiniLMTextEncoder) -> None:
    env = _client(bridge.url)
    try:
        nav = _navigator(env, bridge.bridge.env, text)
        res = nav.find("bed", max_steps=150)
        assert res.found and res.reason == StopReason.REACHED and res.object is not None
        st = bridge.bridge.env.privileged.state
        assert bridge.bridge.env.world.geodesic_to_goal("bed", st.x_m, st.y_m) < 0.1
    finally:
        env.close()


def test_mcp_server_over_http_survives_the_bridge_going_away(
    bridge: BridgeServer, text: MiniLMTextEncoder
) -> None:
    env = _client(bridge.url, read_retries=1, backoff_s=0.01, read_timeout_s=0.5)
    session = RobotSession(_navigator(env, bridge.bridge.env, text))
    server = build_server(ServerSettings(output_dir=None), lambda _: session)
    seen: list[float] = []

    async def scenario() -> None:
        async with Client(server) as c:

            async def progress(p: float, total: float | None, msg: str | None) -> None:
                seen.append(p)
                if len(seen) == 5:
                    await asyncio.to_thread(bridge.stop)  # the robot goes away mid-call

            r = await c.call_tool(
                "find_object", {"query": "toilet", "max_steps": 100}, progress_callback=progress
            )
            assert r.is_error
            msg = r.content[0].text  # type: ignore[union-attr]
            assert bridge.url in msg and ("did not" in msg or "refused" in msg)
            # the server keeps answering
            st = await c.call_tool("get_status", {})
            assert not st.is_error
            # the bridge comes back: the next call works and finds the bed
            await asyncio.to_thread(bridge.start)
            ok = await c.call_tool("find_object", {"query": "bed", "max_steps": 150})
            assert not ok.is_error, ok.content
            assert ok.structured_content is not None and ok.structured_content["found"]

    asyncio.run(scenario())
    env.close()
    assert len(seen) >= 5


def test_server_settings_drive_a_robot_with_models(bridge: BridgeServer, tiny_models) -> None:  # type: ignore[no-untyped-def]
    """ranger-mcp --robot-url URL --preset paper: the session drives the bridge with the
    model perception (tiny random models here); a sim preset is refused with the reason."""
    with pytest.raises(ValueError, match="use a model preset such as 'paper'"):
        build_session(ServerSettings(robot_url=bridge.url))
    with pytest.raises(ValueError, match="robot_mode must be"):
        ServerSettings(robot_url=bridge.url, robot_mode="teleport")
    with pytest.raises(ValueError, match="unknown robot_profile 'zippy'; known: habitat, slow"):
        ServerSettings(robot_url=bridge.url, robot_profile="zippy")
    settings = robot_model_settings(bridge.url, tiny_models)
    session = build_session(settings)
    assert isinstance(session.navigator.env, HttpRobotEnv)

    async def scenario() -> None:
        async with Client(build_server(settings, lambda _: session)) as c:
            r = await c.call_tool("find_object", {"query": "bed", "max_steps": 4})
            assert not r.is_error, r.content
            assert r.structured_content is not None and r.structured_content["steps"] <= 4

    before = bridge.bridge.commands
    asyncio.run(scenario())
    assert bridge.bridge.commands > before  # the robot behind the bridge moved
    assert session.navigator.env.stops_sent >= 1  # and was halted when the call ended
    # the server's exit closed the robot link and stopped its watchdog thread
    assert session.navigator.env._http.is_closed
    assert not session.navigator.env.watchdog._thread.is_alive()
