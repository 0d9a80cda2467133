"""Typed configuration of the simulator (scene generation, camera, agent, noise)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ranger.camera import CameraIntrinsics


@dataclass(frozen=True)
class SceneConfig:
    """Procedural apartment generation.

    Attributes:
        seed: scene seed; the same seed always gives the same apartment.
        num_rooms: 3-8 rooms, or None to draw it from the seed.
        ceiling_height_m: floor-to-ceiling height.
        room_area_m2: mean room area used to size the apartment.
    """

    seed: int = 0
    num_rooms: int | None = None
    ceiling_height_m: float = 2.6
    room_area_m2: float = 13.0

    def __post_init__(self) -> None:
        if self.num_rooms is not None and not 3 <= self.num_rooms <= 8:
            raise ValueError(f"num_rooms must be in 3..8, got {self.num_rooms}")
        if self.ceiling_height_m < 2.2:
            raise ValueError(f"ceiling_height_m must be >= 2.2, got {self.ceiling_height_m}")


@dataclass(frozen=True)
class CameraConfig:
    """RGB camera: resolution in pixels and horizontal field of view in degrees."""

    width: int = 640
    height: int = 480
    hfov_deg: float = 79.0

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_hfov(self.width, self.height, self.hfov_deg)


@dataclass(frozen=True)
class AgentConfig:
    """Habitat ObjectNav agent: step sizes, body and camera geometry."""

    camera_height_m: float = 0.88
    radius_m: float = 0.18
    forward_step_m: float = 0.25
    turn_angle_deg: float = 30.0
    tilt_angle_deg: float = 30.0
    max_tilt_deg: float = 60.0

    @property
    def turn_angle_rad(self) -> float:
        return math.radians(self.turn_angle_deg)

    @property
    def tilt_angle_rad(self) -> float:
        return math.radians(self.tilt_angle_deg)


@dataclass(frozen=True)
class ActuationNoiseConfig:
    """Seeded Gaussian actuation noise (LoCoBot-like magnitudes), one standard deviation.

    Attributes:
        enabled: off gives exact commanded motion.
        forward_sigma_m: error along the heading on move_forward.
        lateral_sigma_m: sideways drift on move_forward.
        forward_yaw_sigma_deg: heading change caused by a move_forward.
        turn_sigma_deg: error of the turned angle on turn_left / turn_right.
        turn_translation_sigma_m: base translation during an in-place turn.
    """

    enabled: bool = True
    forward_sigma_m: float = 0.025
    lateral_sigma_m: float = 0.01
    forward_yaw_sigma_deg: float = 1.0
    turn_sigma_deg: float = 2.0
    turn_translation_sigma_m: float = 0.005


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulated environment needs besides the scene."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    noise: ActuationNoiseConfig = field(default_factory=ActuationNoiseConfig)
    nav_resolution_m: float = 0.05
    seed: int = 0
