"""Discrete actions as motion: per-robot profiles and the velocity caps that bound them.

A profile says how far one move_forward goes and how far one turn turns, and how fast;
a robot that has its own step API executes the action itself, one that only takes
velocities gets (linear, angular, duration) from velocity_command(). look_up / look_down
tilt the camera, which a base cannot do: they become no motion (duration 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from ranger.envs.base import Action


@dataclass(frozen=True)
class MotionLimits:
    """Hard caps on any velocity command (m/s, rad/s, s)."""

    max_linear_m_s: float = 0.5
    max_angular_rad_s: float = 1.0
    max_duration_s: float = 3.0

    def check(self, linear_m_s: float, angular_rad_s: float, duration_s: float) -> None:
        """ValueError naming the cap a command breaks (or a non-finite / negative value)."""
        vals = (linear_m_s, angular_rad_s, duration_s)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"velocity command {vals} is not finite")
        if duration_s < 0:
            raise ValueError(f"duration_s must be >= 0, got {duration_s}")
        if abs(linear_m_s) > self.max_linear_m_s:
            raise ValueError(
                f"linear speed {linear_m_s} m/s is over the cap of {self.max_linear_m_s}"
            )
        if abs(angular_rad_s) > self.max_angular_rad_s:
            raise ValueError(
                f"angular speed {angular_rad_s} rad/s is over the cap of {self.max_angular_rad_s}"
            )
        if duration_s > self.max_duration_s:
            raise ValueError(f"duration {duration_s} s is over the cap of {self.max_duration_s}")


@dataclass(frozen=True)
class VelocityCommand:
    """Drive at linear_m_s (forward positive) and angular_rad_s (CCW positive) for duration_s."""

    linear_m_s: float
    angular_rad_s: float
    duration_s: float


@dataclass(frozen=True)
class ActionProfile:
    """One robot's discrete action sizes and speeds (meters, degrees, m/s, rad/s)."""

    forward_m: float = 0.25
    turn_deg: float = 30.0
    linear_m_s: float = 0.25
    angular_rad_s: float = 0.5

    def velocity_command(self, action: Action) -> VelocityCommand:
        """The timed velocity command that performs an action."""
        turn = math.radians(self.turn_deg)
        if action == Action.MOVE_FORWARD:
            return VelocityCommand(self.linear_m_s, 0.0, self.forward_m / self.linear_m_s)
        if action == Action.TURN_LEFT:
            return VelocityCommand(0.0, self.angular_rad_s, turn / self.angular_rad_s)
        if action == Action.TURN_RIGHT:
            return VelocityCommand(0.0, -self.angular_rad_s, turn / self.angular_rad_s)
        return VelocityCommand(0.0, 0.0, 0.0)

    def check(self, limits: MotionLimits) -> None:
        """ValueError if any action of this profile would break the caps."""
        if (
            self.forward_m <= 0
            or self.turn_deg <= 0
            or self.linear_m_s <= 0
            or self.angular_rad_s <= 0
        ):
            raise ValueError(f"action profile values must be positive: {self}")
        for a in (Action.MOVE_FORWARD, Action.TURN_LEFT):
            c = self.velocity_command(a)
            limits.check(c.linear_m_s, c.angular_rad_s, c.duration_s)


#: named profiles: Habitat's step sizes at a cautious indoor speed, and a slow one
ACTION_PROFILES: Mapping[str, ActionProfile] = MappingProxyType(
    {
        "habitat": ActionProfile(),
        "slow": ActionProfile(linear_m_s=0.15, angular_rad_s=0.35),
    }
)
