"""The reference HTTP robot bridge: the built-in simulator served over protocol.py.

It lets the whole stack run against a "remote robot" on one machine. It serves RGB, the
simulator's depth and pose as the robot's depth camera and odometry (a robot with an
RGB-D camera and wheel odometry), discrete actions, and velocity commands, which it
executes as the nearest whole number of discrete steps (the simulator moves in steps).
An e-stop flag refuses motion until cleared; /v1/stop halts (in the simulator every step
ends at rest, so stop only records the request).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from ranger.envs.base import Action
from ranger.envs.robot.protocol import RobotInfo, encode_depth, encode_image
from ranger.envs.sim.env import SimEnv


class SimBridge:
    """State of one bridged simulator (thread-safe; requests run in a thread pool)."""

    def __init__(self, env: SimEnv, name: str = "ranger-sim") -> None:
        self.env = env
        self.name = name
        self.lock = threading.Lock()
        self.estop = False
        self.stops = 0
        self.commands = 0
        self._busy = False

    def info(self) -> RobotInfo:
        return RobotInfo(
            self.name,
            self.env.intrinsics,
            self.env.camera_height_m,
            ("action", "velocity"),
            True,
            True,
        )

    def app(self) -> Starlette:
        return Starlette(
            routes=[
                Route("/v1/info", self._info),
                Route("/v1/frame", self._frame),
                Route("/v1/depth", self._depth),
                Route("/v1/odometry", self._odometry),
                Route("/v1/status", self._status),
                Route("/v1/action", self._action, methods=["POST"]),
                Route("/v1/velocity", self._velocity, methods=["POST"]),
                Route("/v1/stop", self._stop, methods=["POST"]),
            ]
        )

    # -- reads -------------------------------------------------------------------------------
    def _info(self, request: Request) -> Response:
        return JSONResponse(self.info().to_json())

    def _frame(self, request: Request) -> Response:
        fmt = request.query_params.get("format", "jpeg")
        if fmt not in ("jpeg", "png"):
            return _error(422, f"format must be jpeg or png, got {fmt!r}")
        with self.lock:
            f = self.env.observe()
        return Response(
            encode_image(f.rgb, fmt),
            media_type=f"image/{fmt}",
            headers={"X-Frame-Index": str(f.index), "X-Timestamp-S": f"{f.timestamp_s:.6f}"},
        )

    def _check_index(self, request: Request) -> Response | None:
        raw = request.query_params.get("frame_index")
        if raw is not None and not raw.lstrip("-").isdigit():
            return _error(422, f"frame_index must be an integer, got {raw!r}")
        if raw is not None and int(raw) != self.env.privileged.frame_index:
            return _error(
                409, f"frame {raw} is gone; the robot is at frame {self.env.privileged.frame_index}"
            )
        return None

    def _depth(self, request: Request) -> Response:
        with self.lock:
            if (err := self._check_index(request)) is not None:
                return err
            depth = self.env.privileged.render().depth_m
        return Response(encode_depth(depth), media_type="image/png")

    def _odometry(self, request: Request) -> Response:
        with self.lock:
            if (err := self._check_index(request)) is not None:
                return err
            T = self.env.privileged.T_world_cam
            idx = self.env.privileged.frame_index
        return JSONResponse({"frame_index": idx, "T_world_cam": T.tolist()})

    def _status(self, request: Request) -> Response:
        return JSONResponse(
            {
                "busy": self._busy,
                "estop": self.estop,
                "frame_index": self.env.privileged.frame_index,
            }
        )

    # -- motion ------------------------------------------------------------------------------
    def _run(self, actions: list[Action]) -> Response:
        if self.estop:
            return _error(409, "e-stop is engaged; motion refused")
        with self.lock:
            self._busy = True
            try:
                for a in actions:
                    self.env.act(a)
                self.commands += 1
            finally:
                self._busy = False
            return JSONResponse({"frame_index": self.env.privileged.frame_index})

    async def _action(self, request: Request) -> Response:
        body = await _json(request)
        try:
            action = Action(str(body.get("action")))
        except ValueError:
            return _error(422, f"unknown action {body.get('action')!r}")
        if action == Action.STOP:
            return _error(422, "stop is not a motion; POST /v1/stop halts the robot")
        return await _in_thread(self._run, [action])

    async def _velocity(self, request: Request) -> Response:
        body = await _json(request)
        try:
            v, w, t = (float(body[k]) for k in ("linear_m_s", "angular_rad_s", "duration_s"))
        except (KeyError, TypeError, ValueError):
            return _error(422, "velocity needs numbers linear_m_s, angular_rad_s, duration_s")
        if not all(math.isfinite(x) for x in (v, w, t)) or t < 0:
            return _error(422, "velocity values must be finite and duration_s >= 0")
        if v < 0:
            return _error(422, "this robot cannot drive backwards")
        return await _in_thread(self._run, steps_for_velocity(self.env, v, w, t))

    def _stop(self, request: Request) -> Response:
        self.stops += 1
        return JSONResponse({"stopped": True})


def steps_for_velocity(
    env: SimEnv, linear_m_s: float, angular_rad_s: float, duration_s: float
) -> list[Action]:
    """The simulator's discrete steps nearest to a velocity held for duration_s: whole
    forward steps for the distance, then whole turns for the angle."""
    agent = env.world.config.agent
    steps = round(abs(linear_m_s) * duration_s / agent.forward_step_m)
    turns = round(math.degrees(abs(angular_rad_s) * duration_s) / agent.turn_angle_deg)
    turn = Action.TURN_LEFT if angular_rad_s > 0 else Action.TURN_RIGHT
    return [Action.MOVE_FORWARD] * steps + [turn] * turns


async def _json(request: Request) -> dict[str, Any]:
    try:
        body = await request.json()
    except ValueError:
        return {}
    return body if isinstance(body, dict) else {}


async def _in_thread(fn: Any, *args: Any) -> Response:
    from starlette.concurrency import run_in_threadpool

    return await run_in_threadpool(fn, *args)


def _error(status: int, msg: str) -> JSONResponse:
    return JSONResponse({"error": msg}, status_code=status)


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LoopbackServer:
    """An ASGI app served by uvicorn on 127.0.0.1 in a thread; stop() and start() again."""

    def __init__(self, app: Any, port: int | None = None) -> None:
        self.app = app
        self.port = port or free_loopback_port()
        self._server: Any = None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 10.0) -> None:
        import uvicorn

        cfg = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="error")
        self._server = uvicorn.Server(cfg)
        self._thread = threading.Thread(target=self._server.run, daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise RuntimeError(f"the bridge did not start on port {self.port}")
            time.sleep(0.02)

    def stop(self) -> None:
        if self._server is not None and self._thread is not None:
            self._server.should_exit = True
            self._thread.join(timeout=10)
            self._server = None
