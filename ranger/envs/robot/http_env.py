"""An Environment over the HTTP robot bridge protocol (protocol.py), with httpx.

Reads (info, frame, depth, odometry, status) retry with exponential backoff on transport
errors and 5xx answers; motion is sent once and never retried, since a command that timed
out may still have been executed. When a command fails the client sends stop (best effort)
and raises RobotConnectionError naming the URL, so the navigator's call ends cleanly. A
watchdog stops the robot when no frame or command passes for watchdog_s during a motion
call (the navigator stalled or the link dropped).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import httpx
import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Action, Frame
from ranger.envs.robot.motion import ActionProfile, MotionLimits
from ranger.envs.robot.protocol import RobotInfo, decode_depth, decode_image, parse_pose
from ranger.envs.robot.safety import Watchdog


class MotionMode(StrEnum):
    """How the robot is driven: the bridge's discrete action API, or timed velocity
    commands (the bridge announces which it offers)."""

    ACTION = "action"
    VELOCITY = "velocity"


class RobotConnectionError(RuntimeError):
    """The robot did not answer (or answered an error) and the motion was stopped."""


class RobotFrameError(ValueError):
    """A frame, depth image or pose from the robot was unusable (size, encoding, index)."""


@dataclass(frozen=True)
class HttpRobotConfig:
    """Bridge URL and timing: per-request timeouts (s), read retries and the first backoff
    (doubled each retry), the watchdog timeout, whether to drive by the robot's own action
    API ("action") or by timed velocity commands ("velocity"), the action sizes and the
    velocity caps. camera_hfov_deg is used when the bridge announces no intrinsics."""

    base_url: str
    read_timeout_s: float = 2.0
    motion_timeout_s: float = 10.0
    read_retries: int = 3
    backoff_s: float = 0.1
    watchdog_s: float = 5.0
    mode: MotionMode = MotionMode.ACTION
    profile: ActionProfile = field(default_factory=ActionProfile)
    limits: MotionLimits = field(default_factory=MotionLimits)
    camera_hfov_deg: float = 79.0

    def __post_init__(self) -> None:
        if not self.base_url.startswith(("http://", "https://")):
            raise ValueError(
                f"robot URL must start with http:// or https://, got {self.base_url!r}"
            )
        if self.mode not in tuple(MotionMode):
            raise ValueError(f"mode must be 'action' or 'velocity', got {self.mode!r}")
        if (
            self.read_retries < 0
            or self.read_timeout_s <= 0
            or self.motion_timeout_s <= 0
            or self.watchdog_s <= 0
        ):
            raise ValueError("timeouts (read, motion, watchdog) must be > 0 and retries >= 0")
        self.profile.check(self.limits)


class HttpRobotEnv:
    """Environment (RGB frames in, discrete actions out) and DepthPoseSource when the
    bridge serves depth and odometry."""

    def __init__(
        self, config: HttpRobotConfig, transport: httpx.BaseTransport | None = None
    ) -> None:
        self.config = config
        self._url = config.base_url.rstrip("/")
        self._http = httpx.Client(base_url=self._url, transport=transport)
        self._lock = threading.Lock()  # one request at a time (the watchdog's stop excepted)
        try:
            self.info = RobotInfo.from_json(self._get_json("/v1/info"))
            if config.mode not in self.info.modes:
                raise ValueError(
                    f"the robot at {self._url} offers {list(self.info.modes)}, not {str(config.mode)!r}"
                )
        except Exception:
            self._http.close()
            raise
        self._intrinsics = self.info.intrinsics
        self.stops_sent = 0
        self.watchdog = Watchdog(config.watchdog_s, self._watchdog_stop)

    # -- Environment ---------------------------------------------------------------------
    @property
    def intrinsics(self) -> CameraIntrinsics | None:
        return self._intrinsics

    @property
    def camera_height_m(self) -> float:
        return self.info.camera_height_m

    def observe(self) -> Frame:
        r = self._get("/v1/frame", params={"format": "jpeg"})
        self.watchdog.kick()
        rgb = decode_image(r.content)
        if rgb is None:
            raise RobotFrameError(
                f"the frame from {self._url}/v1/frame is not a JPEG or PNG colour image "
                f"(content-type {r.headers.get('content-type')!r}, {len(r.content)} bytes)"
            )
        i = self._intrinsics
        if i is not None and (rgb.shape[1], rgb.shape[0]) != (i.width, i.height):
            raise RobotFrameError(
                f"the frame from {self._url}/v1/frame is {rgb.shape[1]}x{rgb.shape[0]}, "
                f"the robot announced a {i.width}x{i.height} camera"
            )
        if i is None:
            self._intrinsics = CameraIntrinsics.from_hfov(
                rgb.shape[1], rgb.shape[0], self.config.camera_hfov_deg
            )
        try:
            index = int(r.headers["x-frame-index"])
            stamp = float(r.headers.get("x-timestamp-s", time.time()))
        except (KeyError, ValueError):
            raise RobotFrameError(
                f"the frame from {self._url}/v1/frame has no X-Frame-Index"
            ) from None
        return Frame(rgb, stamp, index)

    def act(self, action: Action) -> None:
        """Execute one action (blocking). Never retried; on failure stop is sent."""
        action = Action(action)
        if action == Action.STOP:
            return  # the end of an episode, not a motion
        if self.config.mode == MotionMode.ACTION:
            body: dict[str, Any] = {"action": action.value}
            path = "/v1/action"
        else:
            c = self.config.profile.velocity_command(action)
            self.config.limits.check(c.linear_m_s, c.angular_rad_s, c.duration_s)
            body = {
                "linear_m_s": c.linear_m_s,
                "angular_rad_s": c.angular_rad_s,
                "duration_s": c.duration_s,
            }
            path = "/v1/velocity"
        self.watchdog.arm()
        try:
            with self._lock:
                r = self._http.post(path, json=body, timeout=self.config.motion_timeout_s)
            r.raise_for_status()
        except httpx.HTTPError as err:
            stopped = self.halt()
            raise RobotConnectionError(
                f"the robot at {self._url} did not complete {action.value} ({_describe(err)}); "
                + ("a stop was sent" if stopped else "sending stop failed too: check the robot")
            ) from None
        self.watchdog.disarm()  # done: the protocol leaves the robot at rest

    # -- DepthPoseSource -----------------------------------------------------------------------
    def depth_and_pose(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """The robot's depth image and odometry pose of this frame (needs both served)."""
        if not (self.info.depth and self.info.odometry):
            raise RobotFrameError(f"the robot at {self._url} serves no depth and odometry")
        params = {"frame_index": frame.index}
        depth = decode_depth(self._get("/v1/depth", params=params).content)
        if depth is None:
            raise RobotFrameError(f"the depth from {self._url}/v1/depth is not a 16-bit PNG")
        if depth.shape != (frame.height, frame.width):
            raise RobotFrameError(
                f"the depth from {self._url} is {depth.shape[1]}x{depth.shape[0]}, the frame {frame.width}x{frame.height}"
            )
        idx, T = parse_pose(self._get_json("/v1/odometry", params=params))
        if idx != frame.index:
            raise RobotFrameError(f"odometry is for frame {idx}, not frame {frame.index}")
        return depth, T

    # -- safety ----------------------------------------------------------------------------
    def halt(self) -> bool:
        """Stop the robot now and disarm the watchdog; False when the stop did not get through."""
        self.watchdog.disarm()
        return self._send_stop()

    def status(self) -> dict[str, Any]:
        doc = self._get_json("/v1/status")
        return doc if isinstance(doc, dict) else {}

    def close(self) -> None:
        self.watchdog.close()
        self._http.close()

    def _watchdog_stop(self) -> None:
        self._send_stop()

    def _send_stop(self) -> bool:
        # not under the request lock: a stop must get out while a command hangs
        for _ in range(2):
            try:
                self._http.post("/v1/stop", timeout=self.config.read_timeout_s).raise_for_status()
                self.stops_sent += 1
                return True
            except Exception:  # HTTP errors, or a client already closed: report, never raise
                continue
        return False

    # -- reads -------------------------------------------------------------------------------
    def _get(self, path: str, params: dict[str, Any] | None = None) -> httpx.Response:
        delay = self.config.backoff_s
        last: Exception | None = None
        for attempt in range(self.config.read_retries + 1):
            try:
                with self._lock:
                    r = self._http.get(path, params=params, timeout=self.config.read_timeout_s)
                if r.status_code < 500:
                    r.raise_for_status()
                    return r
                last = httpx.HTTPStatusError(f"{r.status_code}", request=r.request, response=r)
            except httpx.TransportError as err:  # connect / read timeouts, refused, reset
                last = err
            except httpx.HTTPStatusError as err:  # 4xx: asking again will not help
                raise RobotConnectionError(
                    f"the robot at {self._url} refused GET {path}: {_describe(err)}"
                ) from None
            if attempt < self.config.read_retries:
                time.sleep(delay)
                delay *= 2
        assert last is not None
        raise RobotConnectionError(
            f"the robot at {self._url} did not answer GET {path} after "
            f"{self.config.read_retries + 1} tries ({_describe(last)})"
        )

    def _get_json(self, path: str, params: dict[str, Any] | None = None) -> Any:
        r = self._get(path, params)
        try:
            return r.json()
        except ValueError:
            raise RobotFrameError(f"GET {self._url}{path} did not return JSON") from None


def _describe(err: Exception) -> str:
    if isinstance(err, httpx.HTTPStatusError):
        try:
            detail = err.response.json().get("error", "")
        except ValueError:
            detail = err.response.text[:200]
        return f"HTTP {err.response.status_code} {detail}".strip()
    if isinstance(err, httpx.TimeoutException):
        return f"timed out: {type(err).__name__}"
    return f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
