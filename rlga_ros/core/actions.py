"""The discrete action set: angular velocities at the robot's constant linear speed.

The paper keeps the Nomad200's linear speed at 0.1524 m/s and lets the learner choose only how to turn.
Five angular speeds are enough to follow a wall: going straight, two gentle and two sharp turns. The
sharpest turn (0.6 rad/s, radius 0.25 m at 0.1524 m/s) is what a convex corner needs to stay inside the
0.25–0.75 m distance band; the gentle ones (0.3 rad/s) correct drift without oscillating. Fewer actions
mean fewer Q-values to learn (220 states × 5 actions), which matters more than fine steering here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_ANGULAR_SPEEDS: tuple[float, ...] = (0.6, 0.3, 0.0, -0.3, -0.6)
"""rad/s, left (CCW) positive; index 2 = straight ahead."""


@dataclass(frozen=True)
class ActionSet:
    """Maps an action index to a (linear, angular) velocity command."""

    angular_speeds: tuple[float, ...] = DEFAULT_ANGULAR_SPEEDS
    linear_speed: float = 0.1524

    def __post_init__(self) -> None:
        if len(self.angular_speeds) < 2:
            raise ValueError(f"actions.angular_speeds needs at least 2 actions, got {list(self.angular_speeds)}")
        for w in self.angular_speeds:
            if not math.isfinite(w):
                raise ValueError(f"actions.angular_speeds must be finite, got {w!r}")
        if len(set(self.angular_speeds)) != len(self.angular_speeds):
            raise ValueError(f"actions.angular_speeds has duplicates: {list(self.angular_speeds)}")
        if not (math.isfinite(self.linear_speed) and self.linear_speed > 0):
            raise ValueError(f"actions.linear_speed must be > 0, got {self.linear_speed!r}")

    @property
    def n(self) -> int:
        return len(self.angular_speeds)

    def command(self, action: int) -> tuple[float, float]:
        """(v, w) for an action index."""
        if not 0 <= action < self.n:
            raise ValueError(f"action {action} outside 0..{self.n - 1}")
        return self.linear_speed, self.angular_speeds[action]

    def nearest(self, angular_speed: float) -> int:
        """Index of the action closest to a measured angular speed (used when reading recorded cmd_vel)."""
        return min(range(self.n), key=lambda i: abs(self.angular_speeds[i] - angular_speed))
