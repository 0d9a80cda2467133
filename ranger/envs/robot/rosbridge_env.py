"""ROS 2 without a ROS install: an Environment over rosbridge's WebSocket JSON protocol.

The client speaks rosbridge v2 (op advertise / subscribe / publish) with the `websockets`
library: camera frames from sensor_msgs/CompressedImage or sensor_msgs/Image, depth from
sensor_msgs/Image (16UC1 millimetres or 32FC1 meters), pose from nav_msgs/Odometry (the base
pose; the camera sits camera_height_m above it, pitched by camera_pitch_rad), motion as
geometry_msgs/Twist or TwistStamped (newer Nav2 stacks use stamped). A discrete action is a
timed velocity command from the ActionProfile, published at publish_hz (bases expect a
stream) and followed by a zero twist. After a command, observe() waits for a frame that
arrived at least settle_s after the robot came to rest.

Faults: a dropped connection or no frame within frame_timeout_s raises RobotConnectionError
naming the URL (a zero twist is attempted first); a frame in an unknown encoding or of the
wrong size raises RobotFrameError; the watchdog publishes a zero twist when the loop stalls.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics, T_world_cam_from_agent
from ranger.envs.base import Action, Frame
from ranger.envs.robot.http_env import RobotConnectionError, RobotFrameError
from ranger.envs.robot.motion import ActionProfile, MotionLimits, VelocityCommand
from ranger.envs.robot.safety import Watchdog

IMAGE_TYPES = ("sensor_msgs/CompressedImage", "sensor_msgs/Image")
TWIST_TYPES = ("geometry_msgs/Twist", "geometry_msgs/TwistStamped")


@dataclass(frozen=True)
class RosTopics:
    """Topic names and message types (ROS 2 names; rosbridge accepts either spelling)."""

    image: str = "/camera/color/image_raw/compressed"
    image_type: str = "sensor_msgs/CompressedImage"
    depth: str | None = "/camera/depth/image_raw"
    odometry: str | None = "/odom"
    cmd_vel: str = "/cmd_vel"
    cmd_vel_type: str = "geometry_msgs/Twist"

    def __post_init__(self) -> None:
        if self.image_type not in IMAGE_TYPES:
            raise ValueError(f"image_type must be one of {IMAGE_TYPES}, got {self.image_type!r}")
        if self.cmd_vel_type not in TWIST_TYPES:
            raise ValueError(
                f"cmd_vel_type must be one of {TWIST_TYPES}, got {self.cmd_vel_type!r}"
            )

    @property
    def compressed(self) -> bool:
        """Camera frames come as sensor_msgs/CompressedImage."""
        return self.image_type == "sensor_msgs/CompressedImage"

    @property
    def stamped(self) -> bool:
        """Motion goes out as geometry_msgs/TwistStamped."""
        return self.cmd_vel_type == "geometry_msgs/TwistStamped"


@dataclass(frozen=True)
class RosbridgeConfig:
    """Where rosbridge is, the topics, the camera (intrinsics or an HFOV guess, height and
    pitch above the odometry frame's base), the action sizes and speeds, the velocity caps
    and the timing (seconds): settle_s after the zero twist before a message counts as taken
    at rest (messages carry arrival times, so it covers camera latency and braking), and
    throttle_ms between camera / depth / odometry messages rosbridge forwards."""

    url: str = "ws://127.0.0.1:9090"
    topics: RosTopics = field(default_factory=RosTopics)
    intrinsics: CameraIntrinsics | None = None
    camera_hfov_deg: float = 79.0
    camera_height_m: float = 0.88
    camera_pitch_rad: float = 0.0
    profile: ActionProfile = field(default_factory=ActionProfile)
    limits: MotionLimits = field(default_factory=MotionLimits)
    publish_hz: float = 10.0
    settle_s: float = 0.25
    throttle_ms: int = 100
    frame_timeout_s: float = 2.0
    connect_timeout_s: float = 5.0
    watchdog_s: float = 5.0

    def __post_init__(self) -> None:
        if not self.url.startswith(("ws://", "wss://")):
            raise ValueError(f"rosbridge URL must start with ws:// or wss://, got {self.url!r}")
        if self.publish_hz <= 0 or self.frame_timeout_s <= 0 or self.watchdog_s <= 0:
            raise ValueError("publish_hz, frame_timeout_s and watchdog_s must be > 0")
        self.profile.check(self.limits)


@dataclass(frozen=True)
class _Msg:
    received_s: float
    msg: dict[str, Any]


def twist_message(
    cmd: VelocityCommand | None, stamped: bool, frame_id: str = "base_link"
) -> dict[str, Any]:
    """A geometry_msgs/Twist(Stamped) dict; None is the zero twist."""
    v, w = (0.0, 0.0) if cmd is None else (cmd.linear_m_s, cmd.angular_rad_s)
    twist = {"linear": {"x": v, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": w}}
    if not stamped:
        return twist
    t = time.time()
    sec = int(t)
    return {
        "header": {"stamp": {"sec": sec, "nanosec": int((t - sec) * 1e9)}, "frame_id": frame_id},
        "twist": twist,
    }


def decode_ros_image(msg: dict[str, Any], compressed: bool) -> np.ndarray | None:
    """RGB (H, W, 3) uint8 of a CompressedImage / Image message, None if not decodable."""
    try:
        data = base64.b64decode(msg["data"]) if isinstance(msg["data"], str) else bytes(msg["data"])
    except (KeyError, TypeError, ValueError):
        return None
    if compressed:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        return None if img is None else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = str(msg.get("encoding", ""))
    h, w = int(msg.get("height", 0)), int(msg.get("width", 0))
    if enc not in ("rgb8", "bgr8") or h * w * 3 != len(data):
        return None
    img = np.frombuffer(data, np.uint8).reshape(h, w, 3)
    return img.copy() if enc == "rgb8" else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def decode_ros_depth(msg: dict[str, Any]) -> np.ndarray | None:
    """Depth in meters (NaN unknown) of a 16UC1 (mm) or 32FC1 (m) sensor_msgs/Image."""
    try:
        data = base64.b64decode(msg["data"]) if isinstance(msg["data"], str) else bytes(msg["data"])
        h, w, enc = int(msg["height"]), int(msg["width"]), str(msg["encoding"])
    except (KeyError, TypeError, ValueError):
        return None
    if enc == "16UC1" and len(data) == h * w * 2:
        mm = np.frombuffer(data, "<u2").reshape(h, w)
        d = mm.astype(np.float32) / 1000.0
        d[mm == 0] = np.nan
        return d
    if enc == "32FC1" and len(data) == h * w * 4:
        d = np.frombuffer(data, "<f4").reshape(h, w).astype(np.float32)
        return np.where(d > 0, d, np.nan).astype(np.float32)
    return None


def yaw_of(q: dict[str, Any]) -> float:
    """Yaw (radians) of a geometry_msgs/Quaternion."""
    x, y, z, w = (float(q[k]) for k in ("x", "y", "z", "w"))
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class RosbridgeEnv:
    """Environment and DepthPoseSource over rosbridge (see the module docstring)."""

    def __init__(self, config: RosbridgeConfig) -> None:
        from websockets.exceptions import WebSocketException
        from websockets.sync.client import connect

        self.config = config
        t = config.topics
        self._stack = contextlib.ExitStack()
        try:
            # images travel base64 in JSON: a 640x480 rgb8 frame is 1.2 MB, over the 1 MiB default
            self._ws = self._stack.enter_context(
                connect(config.url, open_timeout=config.connect_timeout_s, max_size=None)
            )
        except (OSError, TimeoutError, WebSocketException) as err:
            raise RobotConnectionError(f"no rosbridge at {config.url}: {err}") from None
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self._latest: dict[str, _Msg] = {}
        self._closed = False
        self._error: str | None = None
        self._rest_since = time.monotonic()
        self._frames = 0
        self._frame_msgs: dict[int, tuple[_Msg, _Msg | None, _Msg | None]] = {}
        self._intrinsics = config.intrinsics
        self.zero_twists_sent = 0
        try:
            self._send({"op": "advertise", "topic": t.cmd_vel, "type": t.cmd_vel_type})
            for topic, typ in (
                (t.image, t.image_type),
                (t.depth, "sensor_msgs/Image"),
                (t.odometry, "nav_msgs/Odometry"),
            ):
                if topic:
                    self._send(
                        {
                            "op": "subscribe",
                            "topic": topic,
                            "type": typ,
                            "queue_length": 1,
                            "throttle_rate": config.throttle_ms,
                        }
                    )
        except RobotConnectionError:
            self._stack.close()
            raise
        self._reader = threading.Thread(
            target=self._read_loop, name="rosbridge-reader", daemon=True
        )
        self._reader.start()
        self.watchdog = Watchdog(config.watchdog_s, self._zero_twist)

    # -- Environment ---------------------------------------------------------------------
    @property
    def intrinsics(self) -> CameraIntrinsics | None:
        return self._intrinsics

    @property
    def camera_height_m(self) -> float:
        return self.config.camera_height_m

    def observe(self) -> Frame:
        t = self.config.topics
        after = self._rest_since + self.config.settle_s
        img = self._wait_for(t.image, after)
        rgb = decode_ros_image(img.msg, t.compressed)
        if rgb is None:
            raise RobotFrameError(
                f"the image on {t.image} from {self.config.url} is not a decodable "
                f"{t.image_type} (encoding {img.msg.get('encoding', img.msg.get('format'))!r})"
            )
        i = self._intrinsics
        if i is None:
            i = self._intrinsics = CameraIntrinsics.from_hfov(
                rgb.shape[1], rgb.shape[0], self.config.camera_hfov_deg
            )
        if (rgb.shape[1], rgb.shape[0]) != (i.width, i.height):
            raise RobotFrameError(
                f"the image on {t.image} is {rgb.shape[1]}x{rgb.shape[0]}, the camera is {i.width}x{i.height}"
            )
        self.watchdog.kick()
        # depth and pose of the same resting state (they may arrive just after the image)
        depth = self._wait_for(t.depth, after) if t.depth else None
        odom = self._wait_for(t.odometry, after) if t.odometry else None
        index = self._frames
        self._frames += 1
        self._frame_msgs = {index: (img, depth, odom)}  # only the newest frame is kept
        return Frame(rgb, img.received_s, index)

    def act(self, action: Action) -> None:
        action = Action(action)
        if action == Action.STOP:
            return
        cmd = self.config.profile.velocity_command(action)
        self.config.limits.check(cmd.linear_m_s, cmd.angular_rad_s, cmd.duration_s)
        stamped = self.config.topics.stamped
        self.watchdog.arm()
        try:
            end = time.monotonic() + cmd.duration_s
            period = 1.0 / self.config.publish_hz
            while cmd.duration_s > 0 and time.monotonic() < end:
                self._publish_twist(twist_message(cmd, stamped))
                self.watchdog.kick()
                time.sleep(max(0.0, min(period, end - time.monotonic())))
            self._publish_twist(twist_message(None, stamped))
        except RobotConnectionError:
            self.halt()
            raise
        self._rest_since = time.monotonic()
        self.watchdog.disarm()  # the zero twist is out: at rest

    # -- DepthPoseSource -----------------------------------------------------------------------
    def depth_and_pose(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        t = self.config.topics
        got = self._frame_msgs.get(frame.index)
        if got is None:
            raise RobotFrameError(f"frame {frame.index} is no longer the newest")
        _, depth_msg, odom_msg = got
        if depth_msg is None or odom_msg is None:
            raise RobotFrameError(
                f"no depth on {t.depth!r} or odometry on {t.odometry!r} from {self.config.url} yet"
            )
        depth = decode_ros_depth(depth_msg.msg)
        if depth is None:
            raise RobotFrameError(f"the depth on {t.depth} is not a 16UC1 or 32FC1 image")
        if depth.shape != (frame.height, frame.width):
            raise RobotFrameError(
                f"the depth on {t.depth} is {depth.shape[1]}x{depth.shape[0]}, the frame {frame.width}x{frame.height}"
            )
        try:
            pose = odom_msg.msg["pose"]["pose"]
            x, y = float(pose["position"]["x"]), float(pose["position"]["y"])
            yaw = yaw_of(pose["orientation"])
        except (KeyError, TypeError, ValueError):
            raise RobotFrameError(
                f"the odometry on {t.odometry} is not a nav_msgs/Odometry"
            ) from None
        T = T_world_cam_from_agent(
            x, y, yaw, self.config.camera_pitch_rad, self.config.camera_height_m
        )
        return depth, T

    # -- safety --------------------------------------------------------------------------------
    def halt(self) -> bool:
        """Publish a zero twist now and disarm the watchdog; False if it could not be sent."""
        self.watchdog.disarm()
        return self._zero_twist()

    def close(self) -> None:
        self.watchdog.close()
        self._closed = True
        self._stack.close()
        self._reader.join(timeout=2.0)

    def _zero_twist(self) -> bool:
        try:
            self._publish_twist(twist_message(None, self.config.topics.stamped))
        except RobotConnectionError:
            return False
        self.zero_twists_sent += 1
        return True

    # -- plumbing ----------------------------------------------------------------------------
    def _publish_twist(self, msg: dict[str, Any]) -> None:
        self._send({"op": "publish", "topic": self.config.topics.cmd_vel, "msg": msg})

    def _send(self, doc: dict[str, Any]) -> None:
        if self._error is not None:
            raise RobotConnectionError(f"rosbridge at {self.config.url} is gone ({self._error})")
        try:
            with self._send_lock:
                self._ws.send(json.dumps(doc))
        except Exception as err:  # websockets raises ConnectionClosed / OSError subclasses
            self._error = f"{type(err).__name__}: {err}"
            raise RobotConnectionError(
                f"rosbridge at {self.config.url} is gone ({self._error})"
            ) from None

    def _read_loop(self) -> None:
        try:
            for raw in self._ws:
                doc = json.loads(raw)
                if doc.get("op") == "publish" and isinstance(doc.get("msg"), dict):
                    with self._cond:
                        self._latest[str(doc.get("topic"))] = _Msg(time.monotonic(), doc["msg"])
                        self._cond.notify_all()
        except Exception as err:
            if not self._closed:
                self._error = f"{type(err).__name__}: {err}"
        finally:
            if self._error is None and not self._closed:
                self._error = "connection closed"
            with self._cond:
                self._cond.notify_all()

    def _wait_for(self, topic: str, after_s: float) -> _Msg:
        deadline = time.monotonic() + self.config.frame_timeout_s
        with self._cond:
            while True:
                m = self._latest.get(topic)
                if m is not None and m.received_s >= after_s:
                    return m
                if self._error is not None:
                    raise RobotConnectionError(
                        f"rosbridge at {self.config.url} is gone ({self._error})"
                    )
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RobotConnectionError(
                        f"no new frame on {topic} from {self.config.url} within {self.config.frame_timeout_s} s"
                    )
                self._cond.wait(left)
