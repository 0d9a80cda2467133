"""The HTTP robot bridge protocol (version ranger-robot/1), shared by client and bridges.

All bodies are JSON unless noted; errors are JSON {"error": "..."} with a 4xx/5xx status.

| method | path | request | response |
|---|---|---|---|
| GET | /v1/info | | RobotInfo: name, protocol, intrinsics (or null), camera_height_m, modes ("action", "velocity"), depth, odometry |
| GET | /v1/frame | ?format=jpeg or png | the camera image (image/jpeg, image/png); headers X-Frame-Index, X-Timestamp-S |
| GET | /v1/depth | ?frame_index=N | 16-bit PNG, millimetres, 0 = unknown (only when info.depth); 409 if frame N is gone |
| GET | /v1/odometry | ?frame_index=N | {"frame_index", "T_world_cam": 4x4 rows} camera -> odometry frame, z up (only when info.odometry) |
| POST | /v1/action | {"action": "move_forward"} | {"frame_index"} once the action is done; 409 when stopped by e-stop |
| POST | /v1/velocity | {"linear_m_s", "angular_rad_s", "duration_s"} | {"frame_index"} once done; the robot stops at the end |
| GET | /v1/status | | {"busy", "estop", "frame_index"} |
| POST | /v1/stop | | {"stopped": true}: halt now (any time, also during a command) |

Actions are Habitat's: move_forward, turn_left, turn_right, look_up, look_down (stop ends an
episode and is never sent). A frame index grows by one per executed command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics

PROTOCOL = "ranger-robot/1"


class ProtocolError(ValueError):
    """A bridge answered something this protocol does not allow."""


@dataclass(frozen=True)
class RobotInfo:
    """What a bridge says about its robot."""

    name: str
    intrinsics: CameraIntrinsics | None
    camera_height_m: float
    modes: tuple[str, ...]
    depth: bool
    odometry: bool
    protocol: str = PROTOCOL

    def to_json(self) -> dict[str, Any]:
        i = self.intrinsics
        return {
            "protocol": self.protocol,
            "name": self.name,
            "intrinsics": None
            if i is None
            else {
                "width": i.width,
                "height": i.height,
                "fx": i.fx,
                "fy": i.fy,
                "cx": i.cx,
                "cy": i.cy,
            },
            "camera_height_m": self.camera_height_m,
            "modes": list(self.modes),
            "depth": self.depth,
            "odometry": self.odometry,
        }

    @classmethod
    def from_json(cls, doc: Any) -> RobotInfo:
        """Parse and check a /v1/info body (ProtocolError naming what is wrong)."""
        if not isinstance(doc, dict):
            raise ProtocolError(f"info must be a JSON object, got {type(doc).__name__}")
        if doc.get("protocol") != PROTOCOL:
            raise ProtocolError(f"bridge speaks {doc.get('protocol')!r}, this client {PROTOCOL!r}")
        try:
            raw = doc.get("intrinsics")
            intr = None
            if raw is not None:
                intr = CameraIntrinsics(
                    int(raw["width"]),
                    int(raw["height"]),
                    float(raw["fx"]),
                    float(raw["fy"]),
                    float(raw["cx"]),
                    float(raw["cy"]),
                )
                if intr.width < 1 or intr.height < 1 or intr.fx <= 0 or intr.fy <= 0:
                    raise ProtocolError(f"intrinsics {raw} are not a camera")
            height = float(doc["camera_height_m"])
            modes = tuple(str(m) for m in doc.get("modes", ["action"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ProtocolError(f"info is missing or has a bad field: {e}") from None
        if not (math.isfinite(height) and 0.05 < height < 3.0):
            raise ProtocolError(f"camera_height_m {height} is not plausible (0.05..3 m)")
        if not set(modes) & {"action", "velocity"}:
            raise ProtocolError(f"modes {modes} offer neither 'action' nor 'velocity'")
        return cls(
            str(doc.get("name", "robot")),
            intr,
            height,
            modes,
            bool(doc.get("depth", False)),
            bool(doc.get("odometry", False)),
        )


def encode_image(rgb: np.ndarray, fmt: str = "jpeg", quality: int = 90) -> bytes:
    """RGB (H, W, 3) uint8 -> JPEG or PNG bytes."""
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    if not ok:
        raise ValueError(f"could not encode a {rgb.shape} image as {fmt}")
    return buf.tobytes()


def decode_image(data: bytes) -> np.ndarray | None:
    """JPEG / PNG bytes -> RGB (H, W, 3) uint8, or None if they are not a colour image."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def encode_depth(depth_m: np.ndarray) -> bytes:
    """Depth (meters, NaN / inf / <= 0 unknown) -> 16-bit PNG in millimetres (0 unknown)."""
    mm = np.where(np.isfinite(depth_m) & (depth_m > 0), np.round(depth_m * 1000.0), 0.0)
    ok, buf = cv2.imencode(".png", np.clip(mm, 0, 65535).astype(np.uint16))
    if not ok:
        raise ValueError("could not encode the depth image")
    return buf.tobytes()


def decode_depth(data: bytes) -> np.ndarray | None:
    """16-bit PNG millimetres -> float32 meters with NaN where unknown, or None if not one."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2 or img.dtype != np.uint16:
        return None
    d = img.astype(np.float32) / 1000.0
    d[img == 0] = np.nan
    return d


def parse_pose(doc: Any) -> tuple[int, np.ndarray]:
    """A /v1/odometry body -> (frame index, 4x4 T_world_cam); ProtocolError if malformed."""
    try:
        T = np.asarray(doc["T_world_cam"], dtype=np.float64)
        idx = int(doc["frame_index"])
    except (KeyError, TypeError, ValueError) as e:
        raise ProtocolError(f"odometry is missing or has a bad field: {e}") from None
    if T.shape != (4, 4) or not np.isfinite(T).all() or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ProtocolError(
            f"T_world_cam must be a finite 4x4 rigid transform, got shape {T.shape}"
        )
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3):
        raise ProtocolError("T_world_cam's rotation is not orthonormal")
    return idx, T
