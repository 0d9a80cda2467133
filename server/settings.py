"""Server settings: typed, from CLI flags and RANGER_* environment variables."""

from __future__ import annotations

import ipaddress
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, get_args, get_origin, get_type_hints

if TYPE_CHECKING:
    from ranger.presets import Preset


class Transport(StrEnum):
    STDIO = "stdio"
    HTTP = "http"


# http(s): the ranger-robot/1 HTTP bridge; ws(s): rosbridge (server/app.py picks by scheme)
_ROBOT_URL_SCHEMES = ("http://", "https://", "ws://", "wss://")


@dataclass(frozen=True)
class ServerSettings:
    """What the server runs on and what callers may do.

    Environment: the built-in simulator on a generated apartment (scene_seed, rooms) or a
    scene file; width / height: camera pixels; start_seed: the robot's random start pose.
    Limits: max_steps (per motion call), max_motion_calls, dry_run, confirm_motion (a
    motion call returns its plan and a token first, and moves when called again with it). output_dir: where each
    motion call leaves a PNG of the map (None: nowhere). video_dirs: the only folders preview_video
    reads (RANGER_VIDEO_DIRS: separated by the OS path separator); max_video_s: its cap. Model presets (paper, paper-rgb): the
    detector / segmenter / embedder model ids or folders, offline mode and device. rerun: off, save:PATH.rrd, spawn or
    connect:ADDR (a recording of everything the navigator does). Transport: stdio, or
    streamable HTTP on host:port (loopback unless a bearer token is set)."""

    scene_seed: int = 0
    rooms: int | None = None
    scene_file: Path | None = None
    start_seed: int = 0
    width: int = 640
    height: int = 480
    preset: str = "privileged"
    robot_url: str | None = None
    robot_mode: str = "action"
    robot_profile: str = "habitat"
    ros_image_topic: str = "/camera/color/image_raw/compressed"
    ros_image_type: str = "sensor_msgs/CompressedImage"
    ros_depth_topic: str = "/camera/depth/image_raw"
    ros_odom_topic: str = "/odom"
    ros_cmd_vel_topic: str = "/cmd_vel"
    ros_cmd_vel_type: str = "geometry_msgs/Twist"
    detector_model: str | None = None
    segmenter_model: str | None = None
    embedder_model: str | None = None
    models_offline: bool = False
    device: str = "auto"
    max_steps: int = 500
    max_motion_calls: int | None = None
    dry_run: bool = False
    confirm_motion: bool = False
    output_dir: Path | None = Path("out/server")
    video_dirs: tuple[Path, ...] = ()
    max_video_s: float = 300.0
    rerun: str = "off"
    transport: Transport = Transport.STDIO
    host: str = "127.0.0.1"
    port: int = 8765
    token: str | None = None

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.max_motion_calls is not None and self.max_motion_calls < 0:
            raise ValueError(f"max_motion_calls must be >= 0, got {self.max_motion_calls}")
        if self.width < 32 or self.height < 32:
            raise ValueError(f"camera {self.width}x{self.height} is too small (>= 32x32)")
        from ranger.viz.rerun_log import RerunTarget

        RerunTarget.parse(self.rerun)
        from ranger.envs.robot.motion import ACTION_PROFILES

        if self.robot_profile not in ACTION_PROFILES:
            raise ValueError(
                f"unknown robot_profile {self.robot_profile!r}; known: {', '.join(ACTION_PROFILES)}"
            )
        from ranger.envs.robot.http_env import MotionMode

        if self.robot_mode not in tuple(MotionMode):
            modes = " or ".join(repr(m.value) for m in MotionMode)
            raise ValueError(f"robot_mode must be {modes}, got {self.robot_mode!r}")
        if self.robot_url is not None and not self.robot_url.startswith(_ROBOT_URL_SCHEMES):
            raise ValueError(
                "robot_url must start with http:// or https:// (HTTP robot bridge) or ws:// "
                f"or wss:// (rosbridge), got {self.robot_url!r}"
            )
        if not 0 < self.max_video_s <= 3600:
            raise ValueError(f"max_video_s must be within (0, 3600], got {self.max_video_s}")
        for d in self.video_dirs:
            if not d.is_dir():
                raise ValueError(f"video folder {d} does not exist or is not a folder")
        if not 0 < self.port < 65536:
            raise ValueError(f"port {self.port} is not a TCP port")
        if self.transport == Transport.HTTP and not is_loopback(self.host) and not self.token:
            raise ValueError(
                f"binding to {self.host} exposes the robot to the network: set a bearer token "
                "(--token or RANGER_TOKEN) or bind to 127.0.0.1"
            )

    def nav_preset(self) -> Preset:
        """The navigation preset with the model settings applied (ValueError if unknown or
        an evaluation-only bound)."""
        from ranger.presets import configure_models, get_preset

        preset = get_preset(self.preset)
        if preset.needs_ground_truth:
            raise ValueError(
                f"preset {self.preset!r} is an evaluation bound that reads the simulator's "
                "true distance to the goal; the server takes any other preset"
            )
        return configure_models(
            preset,
            self.detector_model,
            self.segmenter_model,
            self.embedder_model,
            self.models_offline,
            self.device,
        )

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: object) -> ServerSettings:
        """Settings from RANGER_<FIELD> variables (e.g. RANGER_SCENE_SEED=3), then overrides
        (CLI flags, None meaning 'not given')."""
        env = os.environ if env is None else env
        values: dict[str, object] = {}
        for f in fields(cls):
            raw = env.get(f"RANGER_{f.name.upper()}")
            if raw is not None and raw != "":
                values[f.name] = _parse(f.name, raw, cls)
        values.update({k: v for k, v in overrides.items() if v is not None})
        return replace(cls(), **values)  # type: ignore[arg-type]


def _parse(name: str, raw: str, cls: type[ServerSettings]) -> object:
    """raw (an environment variable's text) as the type the field is declared with."""
    kind = get_type_hints(cls)[name]
    args = [a for a in get_args(kind) if a is not type(None)]
    if args and get_origin(kind) is not tuple:  # X | None
        kind = args[0]
    try:
        if kind is bool:
            if raw.lower() not in ("1", "0", "true", "false", "yes", "no"):
                raise ValueError(raw)
            return raw.lower() in ("1", "true", "yes")
        if kind is int:
            return int(raw)
        if kind is float:
            return float(raw)
        if kind is Path:
            return Path(raw)
        if get_origin(kind) is tuple:  # tuple[Path, ...]: the OS path separator between
            return tuple(Path(p) for p in raw.split(os.pathsep) if p)
        if isinstance(kind, type) and issubclass(kind, StrEnum):
            return kind(raw)
        return raw
    except ValueError:
        raise ValueError(f"RANGER_{name.upper()}={raw!r} is not a valid value") from None


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
