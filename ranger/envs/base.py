"""The environment contract: what a real robot exposes, and nothing more.

An environment gives RGB frames, takes discrete actions, and may know its camera
intrinsics and camera height. Ground truth (depth, pose, semantics) is *not* part of this
contract; simulators expose it through a separate, explicitly named privileged interface.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

import numpy as np

from ranger.camera import CameraIntrinsics


class Action(StrEnum):
    """Habitat ObjectNav discrete actions."""

    STOP = "stop"
    MOVE_FORWARD = "move_forward"
    TURN_LEFT = "turn_left"
    TURN_RIGHT = "turn_right"
    LOOK_UP = "look_up"
    LOOK_DOWN = "look_down"


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB camera frame.

    Attributes:
        rgb: (H, W, 3) uint8 image.
        timestamp_s: capture time in seconds since the episode started.
        index: frame counter within the episode.
    """

    rgb: np.ndarray
    timestamp_s: float
    index: int

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


class Environment(Protocol):
    """What the navigator may use: RGB in, discrete actions out."""

    @property
    def intrinsics(self) -> CameraIntrinsics | None:
        """Pinhole intrinsics if known (else the navigator guesses from an HFOV)."""
        ...

    @property
    def camera_height_m(self) -> float:
        """Height of the camera above the floor, meters."""
        ...

    def observe(self) -> Frame:
        """The current camera frame."""
        ...

    def act(self, action: Action) -> None:
        """Execute one discrete action (blocking until it is done)."""
        ...


@runtime_checkable
class Haltable(Protocol):
    """An environment that can be brought to rest at once (real robots): halt() sends stop
    and returns False when the stop could not be delivered."""

    def halt(self) -> bool: ...


@runtime_checkable
class Closeable(Protocol):
    """An environment holding connections or threads (robot bridges) to release at exit."""

    def close(self) -> None: ...
