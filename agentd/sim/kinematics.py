"""Kinematic models: how a commanded body velocity becomes motion under the robot's limits.

The simulator and the loopback driver integrate robots with these same functions. A command is
first **limited** (speed, yaw rate, curvature, acceleration, deceleration and steering rate, per the
model) and then **integrated** exactly along the resulting constant-twist arc over ``dt``.

Models (``KinematicModel``):

* ``ackermann``: forward/backward speed v and curvature κ = ω/v with |κ| ≤ max_curvature, κ changing
  at most ``max_curvature_rate``·dt per step (the servo), no lateral motion, no turning in place.
* ``differential``: v and ω independently limited (point turns allowed), no lateral motion.
* ``holonomic``: v_x, v_y and ω, each limited; |v_y| ≤ max_lateral_speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agentd.core.types import Command, KinematicModel, Limits, Pose, Twist


@dataclass(frozen=True, slots=True)
class KinematicState:
    """Pose (map frame), body twist and, for cars, the current steering curvature (1/m)."""

    pose: Pose
    twist: Twist
    curvature: float = 0.0


def _ramp(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """Move ``current`` toward ``target``: growing magnitude at ``accel``, shrinking at ``decel``."""
    if target == current:
        return current
    speeding_up = abs(target) > abs(current) and (
        current == 0 or math.copysign(1, target) == math.copysign(1, current)
    )
    rate = accel if speeding_up else decel
    step = rate * dt
    if target > current:
        return min(target, current + step)
    return max(target, current - step)


def limit_command(
    state: KinematicState, cmd: Command, lim: Limits, model: KinematicModel, dt: float
) -> tuple[Twist, float]:
    """The twist the robot will actually execute for ``cmd`` over the next ``dt``, and the new curvature.

    Non-finite commands are treated as zero (stop)."""
    vx, vy, w = cmd.vx, cmd.vy, cmd.omega
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(w)):
        vx = vy = w = 0.0
    vx = min(max(vx, -lim.max_speed), lim.max_speed)
    cur = state.twist
    new_vx = _ramp(cur.vx, vx, lim.max_accel, lim.max_decel, dt)
    if model is KinematicModel.ACKERMANN:
        want_k = w / vx if abs(vx) > 1e-6 else state.curvature
        want_k = min(max(want_k, -lim.max_curvature), lim.max_curvature)
        dk = lim.max_curvature_rate * dt
        k = min(max(want_k, state.curvature - dk), state.curvature + dk)
        omega = new_vx * k
        if abs(omega) > lim.max_omega:
            omega = math.copysign(lim.max_omega, omega)
        return Twist(new_vx, 0.0, omega), k
    w = min(max(w, -lim.max_omega), lim.max_omega)
    dw = lim.max_alpha * dt
    new_w = min(max(w, cur.omega - dw), cur.omega + dw)
    new_vy = 0.0
    if model is KinematicModel.HOLONOMIC:
        vy = min(max(vy, -lim.max_lateral_speed), lim.max_lateral_speed)
        new_vy = _ramp(cur.vy, vy, lim.max_accel, lim.max_decel, dt)
    # the combined translational speed never exceeds max_speed
    speed = math.hypot(new_vx, new_vy)
    if speed > lim.max_speed:
        f = lim.max_speed / speed
        new_vx, new_vy = new_vx * f, new_vy * f
    return Twist(new_vx, new_vy, new_w), 0.0


def integrate(pose: Pose, twist: Twist, dt: float) -> Pose:
    """Exact integration of a constant body twist over ``dt`` (s) from ``pose`` (map frame)."""
    th = pose.theta
    w = twist.omega
    if abs(w) < 1e-9:
        c, s = math.cos(th), math.sin(th)
        dx = (twist.vx * c - twist.vy * s) * dt
        dy = (twist.vx * s + twist.vy * c) * dt
        return Pose(pose.x + dx, pose.y + dy, th)
    th2 = th + w * dt
    s1, c1, s2, c2 = math.sin(th), math.cos(th), math.sin(th2), math.cos(th2)
    # ∫ R(θ(t)) (vx, vy) dt with θ(t) = th + w t
    dx = (twist.vx * (s2 - s1) + twist.vy * (c2 - c1)) / w
    dy = (twist.vx * (c1 - c2) + twist.vy * (s2 - s1)) / w
    return Pose(pose.x + dx, pose.y + dy, math.atan2(math.sin(th2), math.cos(th2)))


def step(
    state: KinematicState, cmd: Command, lim: Limits, model: KinematicModel, dt: float
) -> KinematicState:
    """Limit ``cmd`` and integrate one period: the state ``dt`` seconds later."""
    twist, k = limit_command(state, cmd, lim, model, dt)
    return KinematicState(integrate(state.pose, twist, dt), twist, k)
