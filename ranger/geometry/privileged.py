"""PRIVILEGED baseline geometry: the simulator's true pose and depth.

This is the L3MVN-style "RGB + depth + pose" setting used to prove mapping and planning;
it reads the simulator's privileged interface and must never be used on a real robot.
"""

from __future__ import annotations

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Frame
from ranger.envs.sim.env import SimPrivileged
from ranger.geometry.depth_pose import DepthPoseGeometry, DepthPoseGeometryConfig

#: the privileged baseline's settings are those of any depth + pose geometry
PrivilegedGeometryConfig = DepthPoseGeometryConfig


class _TruthSource:
    """The simulator's true depth and camera pose of the current frame."""

    def __init__(self, privileged: SimPrivileged) -> None:
        self._priv = privileged

    def depth_and_pose(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        return self._priv.render().depth_m, self._priv.T_world_cam


class PrivilegedGeometry(DepthPoseGeometry):
    """True pose + depth from the simulator; keyframes by view overlap."""

    def __init__(
        self,
        privileged: SimPrivileged,
        intrinsics: CameraIntrinsics,
        config: DepthPoseGeometryConfig | None = None,
    ) -> None:
        super().__init__(
            _TruthSource(privileged),
            intrinsics,
            privileged.world.config.agent.camera_height_m,
            config,
        )
