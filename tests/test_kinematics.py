from __future__ import annotations

import math

import pytest

from agentd.core.types import Command, KinematicModel, Limits, Pose, Twist
from agentd.sim.kinematics import KinematicState, integrate, step

LIM = Limits(max_speed=1.0, max_accel=2.0, max_decel=4.0, max_omega=2.0, max_alpha=4.0, max_curvature=1.0)


def test_integrate_full_circle_returns_home() -> None:
    p = Pose(1.0, 2.0, 0.3)
    tw = Twist(1.0, 0.0, 1.0)
    q = p
    n = 1000
    for _ in range(n):
        q = integrate(q, tw, 2 * math.pi / n)
    assert (q.x, q.y) == pytest.approx((1.0, 2.0), abs=1e-9)


def test_integrate_holonomic_lateral() -> None:
    q = integrate(Pose(0, 0, math.pi / 2), Twist(0.0, 1.0, 0.0), 1.0)
    assert (q.x, q.y) == pytest.approx((-1.0, 0.0))


@pytest.mark.parametrize("model", list(KinematicModel))
def test_limits_are_respected(model: KinematicModel) -> None:
    s = KinematicState(Pose(0, 0, 0), Twist())
    for _ in range(200):
        prev = s.twist
        s = step(s, Command(5.0, 5.0, 9.0), LIM, model, 0.025)
        assert math.hypot(s.twist.vx, s.twist.vy) <= LIM.max_speed + 1e-12
        assert abs(s.twist.omega) <= LIM.max_omega + 1e-12
        assert s.twist.vx - prev.vx <= LIM.max_accel * 0.025 + 1e-12
        if model is KinematicModel.ACKERMANN:
            assert abs(s.curvature) <= LIM.max_curvature + 1e-12
            assert s.twist.vy == 0.0
        if model is KinematicModel.DIFFERENTIAL:
            assert s.twist.vy == 0.0


def test_ackermann_cannot_turn_in_place() -> None:
    s = KinematicState(Pose(0, 0, 0), Twist())
    for _ in range(40):
        s = step(s, Command(0.0, 0.0, 1.0), LIM, KinematicModel.ACKERMANN, 0.025)
    assert s.pose.theta == 0.0
    d = KinematicState(Pose(0, 0, 0), Twist())
    for _ in range(40):
        d = step(d, Command(0.0, 0.0, 1.0), LIM, KinematicModel.DIFFERENTIAL, 0.025)
    assert d.pose.theta > 0.5


def test_nan_command_stops() -> None:
    s = KinematicState(Pose(0, 0, 0), Twist(1.0, 0, 0))
    s2 = step(s, Command(float("nan"), 0.0, 0.0), LIM, KinematicModel.DIFFERENTIAL, 0.025)
    assert s2.twist.vx == pytest.approx(1.0 - LIM.max_decel * 0.025)
