"""The MCP server through the SDK's in-memory client: every tool, its errors, progress,
cancellation, one motion call at a time, dry run and limits, prompts."""

from __future__ import annotations

import base64
import math
import os
import threading
from collections.abc import Callable
from pathlib import Path

import anyio
import cv2
import numpy as np
import pytest
from mcp import Client
from mcp_types import CallToolResult, ImageContent, TextContent

from ranger.envs.sim.agent import AgentState
from ranger.envs.sim.config import CameraConfig, SimConfig
from ranger.envs.sim.env import SimEnv, SimWorld
from ranger.envs.sim.views import look_at_object
from ranger.navigator import NavResult, StopReason
from ranger.perception.models.config import ModelPerceptionConfig
from ranger.perception.models.loading import ModelNotAvailableError
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.presets import build_sim_navigator, get_preset
from ranger.session import ConfirmationRequest, RobotSession, SafetyLimits, SessionError
from server.app import build_server, build_session
from server.settings import ServerSettings, Transport

pytestmark = pytest.mark.anyio


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="module")
def text() -> MiniLMTextEncoder:
    return MiniLMTextEncoder()


@pytest.fixture(scope="module")
def world(small_scene) -> SimWorld:  # type: ignore[no-untyped-def]
    return SimWorld(small_scene, SimConfig(camera=CameraConfig(320, 240)))


def _bed_start(world: SimWorld) -> AgentState:
    """In the bedroom, facing away from the bed (the look-around finds it)."""
    view = look_at_object(world, world.scene.objects_of("bed")[0])
    assert view is not None
    return AgentState(view.x_m, view.y_m, view.yaw_rad + math.pi)


Factory = Callable[..., Callable[[ServerSettings], RobotSession]]


@pytest.fixture
def factory(world: SimWorld, text: MiniLMTextEncoder) -> Factory:
    def make(**limits: object) -> Callable[[ServerSettings], RobotSession]:
        def build(_: ServerSettings) -> RobotSession:
            env = SimEnv(world, seed=0)
            env.reset(_bed_start(world))
            nav = build_sim_navigator(get_preset("privileged"), env, text)
            return RobotSession(nav, SafetyLimits(**limits))  # type: ignore[arg-type]

        return build

    return make


def _client(factory: Factory, output_dir: Path | None = None, **limits: object) -> Client:
    return Client(build_server(ServerSettings(output_dir=output_dir), factory(**limits)))


def _text(r: CallToolResult) -> str:
    return " ".join(c.text for c in r.content if isinstance(c, TextContent))


async def _steps(c: Client) -> int:
    r = await c.call_tool("get_status", {})
    assert not r.is_error and r.structured_content is not None
    return int(r.structured_content["steps_total"])


async def test_tools_are_listed_with_schemas_and_annotations(factory: Factory) -> None:
    async with _client(factory) as c:
        tools = {t.name: t for t in (await c.list_tools()).tools}
        assert set(tools) == {
            "find_object",
            "navigate_to",
            "list_objects",
            "get_value_map",
            "get_observation",
            "get_status",
            "stop",
            "preview_video",
        }
        for name in ("list_objects", "get_value_map", "get_observation", "get_status"):
            ann = tools[name].annotations
            assert ann is not None and ann.read_only_hint is True
        for name in ("find_object", "navigate_to"):
            ann = tools[name].annotations
            assert ann is not None and ann.read_only_hint is False
            assert tools[name].output_schema is not None
        q = tools["find_object"].input_schema["properties"]["query"]
        assert q["maxLength"] == 500 and "description" in q
        assert "max_steps" in tools["find_object"].input_schema["properties"]
        pv = tools["preview_video"]
        assert pv.annotations is not None and pv.annotations.read_only_hint is False
        assert pv.output_schema is not None and "attached" in pv.output_schema["properties"]
        assert pv.input_schema["required"] == ["path"]


async def test_find_then_read_only_tools(factory: Factory, world: SimWorld, tmp_path: Path) -> None:
    progress: list[tuple[float, float | None, str | None]] = []

    async def on_progress(p: float, total: float | None, msg: str | None) -> None:
        progress.append((p, total, msg))

    async with _client(factory, tmp_path / "maps") as c:
        r = await c.call_tool(
            "find_object", {"query": "bed", "max_steps": 150}, progress_callback=on_progress
        )
        assert not r.is_error, _text(r)
        res = r.structured_content
        assert res is not None and res["found"] is True and res["stop_reason"] == "reached"
        assert res["object"]["label"] == "bed" and 1 <= res["steps"] <= 150
        assert res["distance_m"] is not None and res["distance_m"] < 1.5
        assert "bed" in _text(r) and "Found" in _text(r)
        saved = Path(res["map_file"])
        assert saved.parent == tmp_path / "maps" and saved.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        # progress: increasing step counts out of max_steps, with a readable message
        assert progress and all(t == 150 for _, t, _ in progress)
        assert [p for p, _, _ in progress] == sorted(p for p, _, _ in progress)
        assert progress[-1][2] is not None and "step" in progress[-1][2]

        r = await c.call_tool("list_objects", {"query": "bed", "limit": 5})
        objs = r.structured_content["objects"]  # type: ignore[index]
        assert not r.is_error and 1 <= len(objs) <= 5
        assert objs[0]["label"] == "bed" and objs[0]["id"] == res["object"]["id"]
        # placed by (privileged) depth, not by its floor contact
        assert objs[0]["floor_contact_range_m"] is None
        sims = [o["similarity"] for o in objs]
        assert sims == sorted(sims, reverse=True)
        r = await c.call_tool("list_objects", {"min_confidence": 0.99})
        assert all(o["confidence"] >= 0.99 for o in r.structured_content["objects"])  # type: ignore[index]

        r = await c.call_tool("get_value_map", {"query": "bed"})
        assert not r.is_error
        img = next(b for b in r.content if isinstance(b, ImageContent))
        assert img.mime_type == "image/png"
        png = cv2.imdecode(np.frombuffer(base64.b64decode(img.data), np.uint8), cv2.IMREAD_COLOR)
        meta = r.structured_content
        assert meta is not None and max(png.shape[:2]) <= 512
        assert (meta["width_px"], meta["height_px"]) == (png.shape[1], png.shape[0])
        x0, x1, y0, y1 = meta["bounds_m"]
        assert x0 < x1 and y0 < y1 and meta["resolution_m"] == 0.05
        assert meta["top_cells"] and meta["robot"] is not None
        best = meta["top_cells"][0]
        assert x0 <= best["x_m"] <= x1 and y0 <= best["y_m"] <= y1

        r = await c.call_tool("get_observation", {"max_side_px": 200})
        img = next(b for b in r.content if isinstance(b, ImageContent))
        jpg = cv2.imdecode(np.frombuffer(base64.b64decode(img.data), np.uint8), cv2.IMREAD_COLOR)
        assert img.mime_type == "image/jpeg" and jpg.shape[:2] == (150, 200)

        r = await c.call_tool("get_status", {})
        st = r.structured_content
        assert st is not None and st["steps_total"] == res["steps"] and st["running"] is None
        assert st["objects"] >= 1 and st["mapped_area_m2"] > 1.0

        # navigate_to by label and by id reach the mapped bed; by point goes back
        r = await c.call_tool("navigate_to", {"target": "bed", "max_steps": 100})
        assert not r.is_error and r.structured_content["found"] is True  # type: ignore[index]
        start = _bed_start(world)
        r = await c.call_tool(
            "navigate_to", {"target": {"x_m": start.x_m, "y_m": start.y_m}, "max_steps": 150}
        )
        back = r.structured_content
        assert not r.is_error and back is not None and back["stop_reason"] == "reached"
        assert math.hypot(back["pose"]["x_m"] - start.x_m, back["pose"]["y_m"] - start.y_m) < 0.4


async def test_bad_input_is_refused_and_moves_nothing(factory: Factory) -> None:
    async with _client(factory, max_steps_per_call=200) as c:
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 20})
        assert not r.is_error
        before = await c.call_tool("get_status", {})
        bad: list[tuple[str, dict[str, object], str]] = [
            ("find_object", {"query": ""}, "at least 1 character"),
            ("find_object", {"query": "   "}, "query is empty"),
            ("find_object", {"query": "x" * 10_000}, "at most 500"),
            ("find_object", {"query": "bed", "max_steps": -3}, "greater than or equal to 1"),
            ("find_object", {"query": "bed", "max_steps": 10**9}, "over this server's limit"),
            ("find_object", {"query": 42}, "valid string"),
            ("find_object", {}, "Field required"),
            ("navigate_to", {"target": True}, "Input should be a valid integer"),
            ("navigate_to", {"target": 999}, "no mapped object has id 999"),
            ("navigate_to", {"target": "spaceship"}, "no mapped object matches"),
            ("navigate_to", {"target": {"x_m": 500.0, "y_m": 0.0}}, "outside the mapped area"),
            # regression: the cell index of 1e308 overflowed (an OverflowError, not this)
            ("navigate_to", {"target": {"x_m": 1e308, "y_m": -1e308}}, "(1e+308, -1e+308) m is"),
            ("navigate_to", {"target": {"x_m": "a", "y_m": 0}}, "valid number"),
            ("list_objects", {"limit": 0}, "greater than or equal to 1"),
            ("list_objects", {"min_confidence": 2}, "less than or equal to 1"),
            ("get_value_map", {"query": ""}, "at least 1 character"),
            ("get_observation", {"max_side_px": 5}, "greater than or equal to 16"),
        ]
        # inside the map images' extent but never observed
        meta = (await c.call_tool("get_value_map", {"query": "bed"})).structured_content
        assert meta is not None
        x0, _, y0, _ = meta["bounds_m"]
        bad.append(
            ("navigate_to", {"target": {"x_m": x0 + 0.1, "y_m": y0 + 0.1}}, "outside the mapped")
        )
        for tool, args, message in bad:
            r = await c.call_tool(tool, args)
            assert r.is_error, (tool, args)
            assert message in _text(r), (tool, args, _text(r))
        after = await c.call_tool("get_status", {})
        assert after.structured_content == before.structured_content  # nothing moved


async def test_a_map_that_cannot_be_saved_loses_nothing(
    factory: Factory, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Regression: the map PNG's temporary file stayed behind when the rename failed, and an
    error other than OSError while encoding the map turned the motion's result into an
    error after the robot had moved."""
    out = tmp_path / "maps"
    async with _client(factory, output_dir=out) as c:
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 2})
        assert not r.is_error and r.structured_content is not None
        saved = r.structured_content["map_file"]
        assert saved is not None and Path(saved).is_file()

        def refuse(self: Path, target: Path) -> Path:
            raise OSError("disk full")

        with monkeypatch.context() as m:
            m.setattr(Path, "replace", refuse)
            r = await c.call_tool("find_object", {"query": "bed", "max_steps": 2})
        assert not r.is_error and r.structured_content is not None
        assert r.structured_content["map_file"] is None
        assert sorted(p.name for p in out.iterdir()) == [Path(saved).name]  # no .tmp left

        def broken(self: RobotSession) -> bytes:
            raise RuntimeError("PNG encoder failed")

        with monkeypatch.context() as m:
            m.setattr(RobotSession, "nav_map_png", broken)
            r = await c.call_tool("find_object", {"query": "bed", "max_steps": 2})
        assert not r.is_error and r.structured_content is not None
        assert r.structured_content["steps"] >= 1 and r.structured_content["map_file"] is None


async def test_point_inside_a_wall_is_refused(world: SimWorld, text: MiniLMTextEncoder) -> None:
    env = SimEnv(world, seed=0)
    env.reset(_bed_start(world))
    nav = build_sim_navigator(get_preset("privileged"), env, text)
    session = RobotSession(nav)
    nav.find("bed", 20)
    g = nav.grids
    assert g is not None
    rows, cols = np.nonzero(g.obstacle)
    x, y = g.to_world(int(rows[0]), int(cols[0]))
    async with Client(build_server(ServerSettings(output_dir=None), lambda _: session)) as c:
        steps = await _steps(c)
        r = await c.call_tool("navigate_to", {"target": {"x_m": x, "y_m": y}})
        assert r.is_error and "wall or obstacle" in _text(r)
        assert await _steps(c) == steps
    # the library call checks what the tool's schema checks (top_k 0 gave a wrong slice)
    with pytest.raises(SessionError, match="top_k must be >= 1"):
        session.value_map("bed", top_k=0)


async def test_cancel_stops_the_robot_and_the_next_call_works(factory: Factory) -> None:
    async with _client(factory) as c:
        first = anyio.Event()
        seen: list[float] = []

        async def on_progress(p: float, total: float | None, msg: str | None) -> None:
            seen.append(p)
            if p >= 3:
                first.set()

        async def run(scope: anyio.CancelScope) -> None:
            with scope:
                await c.call_tool(
                    "find_object",
                    {"query": "refrigerator", "max_steps": 400},
                    progress_callback=on_progress,
                )

        scope = anyio.CancelScope()
        async with anyio.create_task_group() as tg:
            tg.start_soon(run, scope)
            with anyio.fail_after(60):
                await first.wait()
            scope.cancel()
            at_cancel = seen[-1]
        # the server has wound the call down promptly: at most the action in flight follows
        with anyio.fail_after(30):
            while True:
                st = (await c.call_tool("get_status", {})).structured_content
                assert st is not None
                if st["running"] is None:
                    break
                await anyio.sleep(0.05)
        steps = st["steps_total"]
        assert at_cancel <= steps <= at_cancel + 3
        await anyio.sleep(0.5)
        assert await _steps(c) == steps
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 5})
        assert not r.is_error and 1 <= r.structured_content["steps"] <= 5  # type: ignore[index]
        assert await _steps(c) > steps


def test_a_call_cancelled_before_it_starts_does_not_move(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    """Regression: a cancel that arrived before the navigator's loop began was cleared."""
    env = SimEnv(world, seed=0)
    env.reset(_bed_start(world))
    session = RobotSession(build_sim_navigator(get_preset("privileged"), env, text))
    stop = threading.Event()
    stop.set()
    res = session.find("bed", 50, cancel=stop)
    assert isinstance(res, NavResult)
    assert res.reason == StopReason.CANCELLED and res.steps == 0
    assert session.status().steps_total == 0
    assert session.shutdown(timeout_s=5.0)


async def test_one_motion_call_at_a_time_and_stop(factory: Factory) -> None:
    async with _client(factory) as c:
        started = anyio.Event()
        results: list[CallToolResult] = []

        async def on_progress(p: float, total: float | None, msg: str | None) -> None:
            started.set()

        async def run() -> None:
            results.append(
                await c.call_tool(
                    "find_object",
                    {"query": "refrigerator", "max_steps": 400},
                    progress_callback=on_progress,
                )
            )

        async with anyio.create_task_group() as tg:
            tg.start_soon(run)
            with anyio.fail_after(60):
                await started.wait()
            r = await c.call_tool("navigate_to", {"target": {"x_m": 0.0, "y_m": 0.0}})
            assert r.is_error and "find_object('refrigerator') is still running" in _text(r)
            # read-only tools answer meanwhile
            for tool, args in (
                ("list_objects", {}),
                ("get_value_map", {"query": "fridge"}),
                ("get_observation", {}),
            ):
                r = await c.call_tool(tool, args)
                assert not r.is_error, (tool, _text(r))
            r = await c.call_tool("get_status", {})
            assert r.structured_content["running"] == "find_object('refrigerator')"  # type: ignore[index]
            r = await c.call_tool("stop", {})
            assert r.structured_content == {"stopped": "find_object('refrigerator')"}
        res = results[0].structured_content
        assert res is not None and res["stop_reason"] == "cancelled" and res["steps"] < 400
        r = await c.call_tool("stop", {})
        assert r.structured_content == {"stopped": None} and "Nothing" in _text(r)


async def test_dry_run_plans_without_moving(factory: Factory, tmp_path: Path) -> None:
    async with _client(factory, tmp_path, dry_run=True) as c:
        r = await c.call_tool("find_object", {"query": "bed"})
        res = r.structured_content
        assert not r.is_error and res is not None
        assert res["dry_run"] is True and res["steps"] == 0 and res["stop_reason"] == "dry_run"
        assert res["plan"]["mode"] in ("explore", "goal", "verify")
        assert "did not move" in _text(r)
        before = (await c.call_tool("get_status", {})).structured_content
        assert before is not None and before["steps_total"] == 0
        yaw = math.radians(before["pose"]["yaw_deg"])  # a point just ahead, in view
        x = round(before["pose"]["x_m"] + 0.5 * math.cos(yaw), 2)
        y = round(before["pose"]["y_m"] + 0.5 * math.sin(yaw), 2)
        r = await c.call_tool("navigate_to", {"target": {"x_m": x, "y_m": y}})
        res = r.structured_content
        assert not r.is_error and res is not None and res["dry_run"] is True, _text(r)
        assert res["plan"]["mode"] == "navigate" and res["plan"]["target_xy_m"] == [x, y]
        after = (await c.call_tool("get_status", {})).structured_content
        assert after == before  # looked once for the first plan; nothing moved since
    assert list(tmp_path.iterdir()) == []  # dry runs leave no map files


async def test_confirmation_gate_before_moving(factory: Factory) -> None:
    async with _client(factory, confirm_motion=True) as c:
        args = {"query": "bed", "max_steps": 3}
        r = await c.call_tool("find_object", args)
        res = r.structured_content
        assert not r.is_error and res is not None and res["stop_reason"] == "needs_confirmation"
        token = res["confirmation_token"]
        assert token and res["steps"] == 0 and res["plan"] is not None
        assert f"confirm={token!r}" in _text(r) and await _steps(c) == 0
        # a wrong token, or the token with other arguments, moves nothing
        for bad in ({**args, "confirm": "nope"}, {**args, "max_steps": 4, "confirm": token}):
            r = await c.call_tool("find_object", bad)
            assert r.structured_content is not None
            assert r.structured_content["stop_reason"] == "needs_confirmation"
        assert await _steps(c) == 0
        r = await c.call_tool("find_object", {**args, "confirm": token})
        assert r.structured_content is not None
        assert r.structured_content["stop_reason"] != "needs_confirmation"
        assert await _steps(c) == 3
        # a token works once
        r = await c.call_tool("find_object", {**args, "confirm": token})
        assert r.structured_content is not None
        assert r.structured_content["stop_reason"] == "needs_confirmation"
        assert await _steps(c) == 3


async def test_motion_call_cap(factory: Factory) -> None:
    async with _client(factory, max_motion_calls=1) as c:
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 3})
        assert not r.is_error
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 3})
        assert r.is_error and "allows 1 motion calls" in _text(r)
        assert await _steps(c) == 3


async def test_prompts(factory: Factory) -> None:
    async with _client(factory) as c:
        names = {p.name for p in (await c.list_prompts()).prompts}
        assert names == {
            "find_and_report",
            "what_have_you_seen",
            "look_before_moving",
            "learn_from_video",
        }
        v = await c.get_prompt("learn_from_video", {"video": "tour.mp4", "what": "bed"})
        vb = v.messages[0].content
        assert isinstance(vb, TextContent) and "preview_video" in vb.text and "tour.mp4" in vb.text
        p = await c.get_prompt("find_and_report", {"what": "toilet"})
        body = p.messages[0].content
        assert isinstance(body, TextContent)
        assert "list_objects" in body.text and "find_object" in body.text and "toilet" in body.text


def test_settings_from_env_and_http_needs_a_token_off_loopback() -> None:
    s = ServerSettings.from_env(
        {"RANGER_SCENE_SEED": "3", "RANGER_DRY_RUN": "true", "RANGER_MAX_MOTION_CALLS": "2"},
        max_steps=50,
    )
    assert (s.scene_seed, s.dry_run, s.max_motion_calls, s.max_steps) == (3, True, 2, 50)
    # every field takes its declared type (parsed by type, not by the field's name)
    typed = ServerSettings.from_env(
        {
            "RANGER_ROOMS": "5",
            "RANGER_SCENE_FILE": "/tmp/scene.json",
            "RANGER_MAX_VIDEO_S": "12.5",
            "RANGER_VIDEO_DIRS": os.pathsep.join(["/tmp", "/"]),
            "RANGER_OUTPUT_DIR": "/tmp/out",
            "RANGER_TRANSPORT": "http",
            "RANGER_ROBOT_MODE": "velocity",
        }
    )
    assert typed.rooms == 5 and typed.scene_file == Path("/tmp/scene.json")
    assert typed.max_video_s == 12.5 and typed.video_dirs == (Path("/tmp"), Path("/"))
    assert typed.output_dir == Path("/tmp/out") and typed.transport is Transport.HTTP
    assert typed.robot_mode == "velocity"
    with pytest.raises(ValueError, match="RANGER_ROOMS='many' is not a valid value"):
        ServerSettings.from_env({"RANGER_ROOMS": "many"})
    with pytest.raises(ValueError, match="robot_mode must be 'action' or 'velocity'"):
        ServerSettings.from_env({"RANGER_ROBOT_MODE": "teleport"})
    with pytest.raises(ValueError, match="RANGER_PORT='x' is not a valid value"):
        ServerSettings.from_env({"RANGER_PORT": "x"})
    with pytest.raises(ValueError, match="set a bearer token"):
        ServerSettings.from_env({"RANGER_TRANSPORT": "http", "RANGER_HOST": "0.0.0.0"})
    ok = ServerSettings.from_env({"RANGER_TRANSPORT": "http", "RANGER_HOST": "0.0.0.0"}, token="t")
    assert ok.token == "t"
    assert ServerSettings.from_env({"RANGER_TRANSPORT": "http"}).host == "127.0.0.1"


def test_model_settings_reach_the_preset(tmp_path: Path) -> None:
    s = ServerSettings.from_env(
        {
            "RANGER_PRESET": "paper",
            "RANGER_EMBEDDER_MODEL": str(tmp_path / "clip"),
            "RANGER_MODELS_OFFLINE": "1",
            "RANGER_DEVICE": "cpu",
        }
    )
    p = s.nav_preset().perception
    assert isinstance(p, ModelPerceptionConfig)
    assert p.embedder.model == str(tmp_path / "clip") and p.runtime.offline
    assert p.runtime.device == "cpu" and p.detector.model == "IDEA-Research/grounding-dino-tiny"
    with pytest.raises(ValueError, match="device must be one of auto, cpu, cuda"):
        ServerSettings(preset="paper", device="tpu").nav_preset()
    with pytest.raises(ValueError, match="simulator's semantic sensor"):
        ServerSettings(detector_model="x").nav_preset()
    # the oracle bound reads the simulator's truth: no server runs it
    with pytest.raises(ValueError, match="evaluation bound"):
        ServerSettings(preset="privileged-oracle-frontier").nav_preset()
    # a missing model folder stops the server before it serves, naming the folder
    with pytest.raises(ModelNotAvailableError, match=r"no config\.json"):
        build_session(s)


class _BrokenStopSim(SimEnv):
    """A robot whose stop command raises (a closed link)."""

    def halt(self) -> bool:
        raise RuntimeError("link closed")


def test_a_failing_stop_does_not_wedge_the_session(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    """Regression: an exception from halt() at the end of a call left the motion lock taken,
    so every later call got BusyError."""
    env = _BrokenStopSim(world, seed=0)
    env.reset(_bed_start(world))
    session = RobotSession(build_sim_navigator(get_preset("privileged"), env, text))
    assert session.find("bed", 2).steps == 2  # type: ignore[union-attr]
    assert session.find("bed", 2).steps == 2  # type: ignore[union-attr]
    assert session.shutdown(timeout_s=1.0)


def test_confirmation_tokens_are_text_safe_and_do_not_outlive_a_move(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    env = SimEnv(world, seed=0)
    env.reset(_bed_start(world))
    session = RobotSession(
        build_sim_navigator(get_preset("privileged"), env, text), SafetyLimits(confirm_motion=True)
    )
    ask_a = session.find("bed", 2)
    ask_b = session.find("chair", 2)
    assert isinstance(ask_a, ConfirmationRequest) and isinstance(ask_b, ConfirmationRequest)
    # a non-ASCII token is refused like any wrong one (it raised TypeError)
    assert isinstance(session.find("bed", 2, confirm="tök€n"), ConfirmationRequest)
    assert not isinstance(session.find("bed", 2, confirm=ask_a.token), ConfirmationRequest)
    # the robot moved: the plan shown for "chair" no longer holds, its token is void
    assert isinstance(session.find("chair", 2, confirm=ask_b.token), ConfirmationRequest)


async def test_find_object_with_the_camera_only_preset(
    world: SimWorld, text: MiniLMTextEncoder
) -> None:
    """The same tool on RGB-only geometry: no depth, no pose from the simulator."""

    def build(_: ServerSettings) -> RobotSession:
        env = SimEnv(world, seed=0)
        env.reset(_bed_start(world))
        return RobotSession(build_sim_navigator(get_preset("rgb"), env, text))

    async with Client(build_server(ServerSettings(preset="rgb"), build)) as c:
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 150})
        assert not r.is_error, _text(r)
        res = r.structured_content
        assert res is not None and res["found"] is True and res["object"]["label"] == "bed"
        r = await c.call_tool("get_status", {})
        assert not r.is_error and r.structured_content is not None


async def test_preview_video_then_find_object(
    world: SimWorld, text: MiniLMTextEncoder, tmp_path: Path
) -> None:
    """A tour video of the place through preview_video, then find_object: the robot starts
    near the tour's end, attaches, and heads for what the video saw."""
    from ranger.context.access import VideoAccess
    from ranger.envs.sim.video import TourConfig, plan_tour, write_tour_video
    from ranger.presets import SimVideoAdapter

    tour = TourConfig(pitch_deg=0.0, pitch_bob_deg=0.5, min_duration_s=15.0, max_duration_s=40.0)
    poses = plan_tour(world, tour)
    videos = tmp_path / "videos"
    write_tour_video(world, poses, videos / "tour.mp4", tour.fps)
    end = poses[-1]
    rows, cols = np.nonzero(world.navgrid.navigable)
    xs, ys = world.navgrid.to_world(rows, cols)
    k = int(np.argmin(np.abs(np.hypot(xs - end.x_m, ys - end.y_m) - 0.7)))

    def build(_: ServerSettings) -> RobotSession:
        env = SimEnv(world, seed=0)
        env.reset(AgentState(float(xs[k]), float(ys[k]), end.yaw_rad + 0.5))
        preset = get_preset("privileged")
        nav = build_sim_navigator(preset, env, text)
        return RobotSession(
            nav, SafetyLimits(), VideoAccess((videos,)), SimVideoAdapter(preset, world, text)
        )

    progress: list[float] = []

    async def on_progress(p: float, total: float | None, message: str | None) -> None:
        progress.append(p)

    async with Client(build_server(ServerSettings(output_dir=None), build)) as c:
        bad = await c.call_tool("preview_video", {"path": "../outside.mp4"})
        assert bad.is_error and "outside the folders" in _text(bad)
        r = await c.call_tool("preview_video", {"path": "tour.mp4"}, progress_callback=on_progress)
        assert not r.is_error, _text(r)
        info = r.structured_content
        assert info is not None and info["frames_read"] == len(poses) and info["keyframes"] >= 10
        assert any(isinstance(b, ImageContent) for b in r.content)
        assert progress and progress[-1] <= len(poses)
        seen = [
            label for label in ("bed", "sofa", "toilet", "tv monitor") if label in info["objects"]
        ]
        assert seen, info["objects"]
        f = await c.call_tool("find_object", {"query": seen[0], "max_steps": 200})
        res = f.structured_content
        assert res is not None and res["found"], _text(f)
        status = await c.call_tool("get_status", {})
        st = status.structured_content
        assert st is not None and st["videos"][0]["video"] == "tour.mp4"
        assert st["videos"][0]["attached"] and st["videos"][0]["attach_step"] is not None


def test_video_settings(tmp_path: Path) -> None:
    s = ServerSettings.from_env({"RANGER_VIDEO_DIRS": f"{tmp_path}", "RANGER_MAX_VIDEO_S": "45.5"})
    assert s.video_dirs == (tmp_path,) and s.max_video_s == 45.5
    with pytest.raises(ValueError, match="does not exist"):
        ServerSettings(video_dirs=(tmp_path / "nope",))
    with pytest.raises(ValueError, match="max_video_s"):
        ServerSettings(max_video_s=0)
