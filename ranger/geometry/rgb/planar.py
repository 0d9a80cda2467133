"""Poses of a wheeled robot on a floor: (x, y, yaw) of the base plus the camera's pitch.

The camera sits camera_height_m above the floor on the rotation axis, so a camera pose is
T_world_cam_from_agent(x, y, yaw, pitch, h). The map frame starts at the first frame: origin
under the camera, x along its initial heading, z up, floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ranger.camera import T_world_cam_from_agent
from ranger.envs.base import Action


def wrap(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class PlanarPose:
    """Robot base on the floor (meters, yaw CCW from +x in radians) and camera pitch (up > 0)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0

    def T_world_cam(self, camera_height_m: float) -> np.ndarray:
        return T_world_cam_from_agent(
            self.x_m, self.y_m, self.yaw_rad, self.pitch_rad, camera_height_m
        )

    def moved(self, forward_m: float, left_m: float, dyaw_rad: float) -> PlanarPose:
        """This pose after a motion given in its own base frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return PlanarPose(
            self.x_m + forward_m * c - left_m * s,
            self.y_m + forward_m * s + left_m * c,
            wrap(self.yaw_rad + dyaw_rad),
            self.pitch_rad,
        )

    def delta_to(self, other: PlanarPose) -> tuple[float, float, float]:
        """(forward_m, left_m, dyaw_rad) of other in this pose's base frame."""
        dx, dy = other.x_m - self.x_m, other.y_m - self.y_m
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * dx + s * dy, -s * dx + c * dy, wrap(other.yaw_rad - self.yaw_rad))

    @property
    def vector(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.yaw_rad])


def constant_velocity(
    prev: PlanarPose, velocity: tuple[float, float, float], sideways_carry: float
) -> PlanarPose:
    """prev moved on by the last frame's motion (forward m, left m, yaw rad), with only
    sideways_carry of its sideways part. A camera on a robot or on a walking person moves
    along its heading; the sideways motion that a frame's fit shows is mostly its heading
    error traded for an offset (correlated at -0.9 on walks of the tour videos), and carried
    on it bends the next prediction the same way."""
    forward_m, left_m, dyaw_rad = velocity
    return prev.moved(forward_m, left_m * sideways_carry, dyaw_rad)


@dataclass(frozen=True)
class MotionModel:
    """What a commanded action does, and how far off it may be (one standard deviation).

    The defaults are Habitat's ObjectNav steps with a margin over LoCoBot-like actuation
    noise (2.5 cm along, 1 cm across, 0.5 cm while turning in place). The translation sigmas
    stay near the actuation's: the fit's pixel noise is independent per match, but its
    errors are not (they share the keyframe's depth), so a wide prior let tracked steps
    wander by 3 cm sideways where the wheels drift by 1. Pitch changes by tilt_rad per look
    action, clipped to +-max_tilt_rad, and is taken as exact (a camera tilt servo does not
    slip the way wheels do)."""

    forward_m: float = 0.25
    turn_rad: float = math.radians(30.0)
    tilt_rad: float = math.radians(30.0)
    max_tilt_rad: float = math.radians(60.0)
    sigma_forward_m: float = 0.03
    sigma_lateral_m: float = 0.015
    sigma_forward_yaw_rad: float = math.radians(3.0)
    sigma_turn_rad: float = math.radians(5.0)
    sigma_turn_translation_m: float = 0.007

    def predict(self, pose: PlanarPose, action: Action | None) -> tuple[PlanarPose, np.ndarray]:
        """The pose after action and the prior's sigmas (forward m, left m, yaw rad)."""
        small = np.array([1e-3, 1e-3, math.radians(0.2)])
        if action == Action.MOVE_FORWARD:
            sig = np.array([self.sigma_forward_m, self.sigma_lateral_m, self.sigma_forward_yaw_rad])
            return pose.moved(self.forward_m, 0.0, 0.0), sig
        if action in (Action.TURN_LEFT, Action.TURN_RIGHT):
            sign = 1.0 if action == Action.TURN_LEFT else -1.0
            sig = np.array(
                [self.sigma_turn_translation_m, self.sigma_turn_translation_m, self.sigma_turn_rad]
            )
            return pose.moved(0.0, 0.0, sign * self.turn_rad), sig
        if action in (Action.LOOK_UP, Action.LOOK_DOWN):
            sign = 1.0 if action == Action.LOOK_UP else -1.0
            pitch = float(
                np.clip(
                    pose.pitch_rad + sign * self.tilt_rad, -self.max_tilt_rad, self.max_tilt_rad
                )
            )
            return PlanarPose(pose.x_m, pose.y_m, pose.yaw_rad, pitch), small
        return pose, small

    def plausible(
        self,
        pred: PlanarPose,
        pose: PlanarPose,
        sigma: np.ndarray,
        action: Action,
        k: float,
    ) -> bool:
        """Whether pose is within k sigmas (forward m, left m, yaw rad) of the prediction
        pred for action: a move may fall short (blocked) but not run on, drift sideways
        or swing its heading far beyond the actuation's spread."""
        fwd, left, dyaw = pred.delta_to(pose)
        short = self.forward_m if action == Action.MOVE_FORWARD else 0.0
        return bool(
            -short - k * sigma[0] <= fwd <= k * sigma[0]
            and abs(left) <= k * sigma[1]
            and abs(dyaw) <= k * sigma[2]
        )
