"""The geometry contract: frame + commanded action in, pose, keyframe decision, point map out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ranger.envs.base import Action, Frame

#: points below this confidence (MASt3R's scale) never reach the maps
CONFIDENCE_THRESHOLD = 1.9


@dataclass(frozen=True, eq=False)
class PointMap:
    """Per-pixel 3D points of one frame at a reduced resolution.

    Attributes:
        points_cam: (h, w, 3) float32 points in the camera frame (OpenCV axes), meters.
        confidence: (h, w) float32 per-point confidence; >= CONFIDENCE_THRESHOLD is trusted.
        stride: pixel stride of this map relative to the full frame.
    """

    points_cam: np.ndarray
    confidence: np.ndarray
    stride: int

    def world_points(self, T_world_cam: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """(N, 3) world points of the pixels selected by a boolean (h, w) mask."""
        p = self.points_cam[mask].astype(np.float64)
        return p @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]

    def confident_world_points(
        self, T_world_cam: np.ndarray, threshold: float = CONFIDENCE_THRESHOLD
    ) -> np.ndarray:
        """(N, 3) world points whose confidence reaches the threshold."""
        return self.world_points(T_world_cam, self.confidence >= threshold)


@dataclass(frozen=True, eq=False)
class GeometryEstimate:
    """What the geometry backend knows after one frame.

    Attributes:
        frame_index: index of the frame this estimate belongs to.
        T_world_cam: (4, 4) camera-to-world pose in the map frame (meters).
        is_keyframe: whether this frame became a keyframe.
        point_map: dense geometry of this frame, or None when there is none for it.
        floor_z_m: height of the floor plane in the map frame.
        tracking_ok: False when tracking is lost (the pose is then a prediction).
        moved: False when a commanded translation evidently did not happen (blocked).
    """

    frame_index: int
    T_world_cam: np.ndarray
    is_keyframe: bool
    point_map: PointMap | None
    floor_z_m: float
    tracking_ok: bool = True
    moved: bool = True


class GeometryBackend(Protocol):
    """Tracks the camera and produces point maps."""

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        ...

    def track(self, frame: Frame, action: Action | None) -> GeometryEstimate:
        """Process a frame; action is the command executed since the previous frame."""
        ...
