"""Value types shared by every layer.

Frames and units (everywhere in agentd):

* The **map frame** is the frame of the vector map: x, y in metres, θ in radians,
  counter-clockwise from +x.
* The **body frame** has its origin at the robot's base link, x forward, y to the left.
* Linear speeds are m/s, angular speeds rad/s, accelerations m/s² and rad/s², times seconds.

All types are immutable (frozen dataclasses) so that ``decide`` can stay pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


@dataclass(frozen=True, slots=True)
class Pose:
    """A planar pose in the map frame: position (m) and heading θ (rad)."""

    x: float
    y: float
    theta: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def is_finite(self) -> bool:
        return math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.theta)


@dataclass(frozen=True, slots=True)
class Twist:
    """A body-frame velocity: forward ``vx`` and lateral ``vy`` (m/s), yaw rate ``omega`` (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0

    @property
    def speed(self) -> float:
        """Translational speed (m/s), always ≥ 0."""
        return math.hypot(self.vx, self.vy)

    def is_finite(self) -> bool:
        return math.isfinite(self.vx) and math.isfinite(self.vy) and math.isfinite(self.omega)


ZERO_TWIST = Twist()


@dataclass(frozen=True, slots=True)
class Footprint:
    """A rectangular robot body in its body frame.

    ``length`` runs along body x and ``width`` along body y (m). The rectangle is centred
    ``base_link_offset`` metres ahead of the base link (positive: the base link sits behind
    the rectangle's centre, as on a car whose base link is the rear axle).
    """

    length: float
    width: float
    base_link_offset: float = 0.0

    @property
    def front(self) -> float:
        """Distance (m) from the base link to the front edge."""
        return self.length / 2 + self.base_link_offset

    @property
    def rear(self) -> float:
        """Body-x coordinate (m) of the rear edge (negative behind the base link)."""
        return -self.length / 2 + self.base_link_offset

    @property
    def half_width(self) -> float:
        return self.width / 2

    @property
    def radius(self) -> float:
        """Radius (m) of the smallest base-link-centred circle containing the rectangle."""
        return math.hypot(max(abs(self.front), abs(self.rear)), self.half_width)

    def corners(self) -> np.ndarray:
        """The four corners in the body frame, counter-clockwise from front-left, shape (4, 2)."""
        f, r, w = self.front, self.rear, self.half_width
        return np.array([[f, w], [r, w], [r, -w], [f, -w]])


class KinematicModel(StrEnum):
    """How a robot can move. Each model is integrated the same way in the simulator and the loopback
    driver (``agentd.sim.kinematics``)."""

    ACKERMANN = "ackermann"  # car: forward arcs with |curvature| ≤ max_curvature, no turn in place
    DIFFERENTIAL = "differential"  # unicycle: (v, ω), point turns
    HOLONOMIC = "holonomic"  # legged / omni: body velocity (vx, vy, ω)


@dataclass(frozen=True, slots=True)
class Limits:
    """Kinodynamic limits of one robot (SI units). Commands never exceed them."""

    max_speed: float
    max_accel: float
    max_decel: float
    max_omega: float
    max_alpha: float
    max_curvature: float
    max_lateral_speed: float = 0.0  # holonomic robots only
    max_curvature_rate: float = 20.0  # Ackermann steering rate, (1/m)/s
    max_lateral_accel: float | None = None  # m/s², centripetal v·|ω| the planner drives at; None: no limit


@dataclass(frozen=True, slots=True)
class Command:
    """A velocity command in the body frame (same units as :class:`Twist`)."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0

    @property
    def twist(self) -> Twist:
        return Twist(self.vx, self.vy, self.omega)

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.omega == 0.0


STOP = Command()


@dataclass(frozen=True, slots=True)
class RobotState:
    """What a robot gossips about itself and what others observe of it.

    ``pose`` in the map frame, ``twist`` in the robot's own body frame, ``max_speed`` (m/s) is
    its static capability (the paper's V_MAX is the first robot's gossiped max speed).
    """

    robot_id: str
    pose: Pose
    twist: Twist
    footprint: Footprint
    max_speed: float
    stamp: float = 0.0  # sender time of the observation (s)
    stale: bool = field(default=False)  # True: not heard from recently; treat as a static obstacle

    def world_velocity(self) -> np.ndarray:
        """Velocity of the base link in the map frame (m/s), shape (2,)."""
        c, s = math.cos(self.pose.theta), math.sin(self.pose.theta)
        return np.array([c * self.twist.vx - s * self.twist.vy, s * self.twist.vx + c * self.twist.vy])
