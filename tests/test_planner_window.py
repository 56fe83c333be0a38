"""The dynamic window (agentd.planner.window): the planner samples only arcs it can follow.

Checked against the kinematic model the simulator and the loopback driver integrate with: an arc
inside the window is reached with at most ``slip`` rad of heading lag; the 1.5 m/s Jackal that
picked a c = −2.5 arc and then c = +2.2 a cycle later (doorway 10, trial 10 at 7bdec84, a jamb
contact) can no longer do so; and decide() keeps its choice inside the window. With a
``max_lateral_accel`` the window also leaves out arcs too sharp for the speed, and decide() drives
its arcs within that limit.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.agent import Memory, Observation, RobotSpec, decide
from agentd.core.config import load_robot_config
from agentd.core.types import Command, KinematicModel, Pose, RobotState, Twist
from agentd.planner.window import MIN_SPEED, lateral_speed_limit, lateral_window, yaw_window
from agentd.sim.kinematics import KinematicState, step
from agentd.sim.runner import RunSpec, _world, run_trial

DT = 0.025
JACKAL = RobotSpec("r0", load_robot_config("jackal"))
F110 = RobotSpec("r0", load_robot_config("f110"))
SPOT = RobotSpec("r0", load_robot_config("spot"))


def _heading_lag(spec: RobotSpec, v: float, omega: float, kappa: float, c: float) -> float:
    """Integrate the robot commanded onto arc c at speed v from yaw rate omega (steering kappa),
    and return how far its heading falls behind the ideal arc's by the time the yaw rate is reached."""
    ks = KinematicState(Pose(0.0, 0.0, 0.0), Twist(v, 0.0, omega), kappa)
    ideal = 0.0
    for _ in range(400):
        ks = step(ks, Command(v, 0.0, v * c), spec.limits, spec.model, DT)
        ideal += v * c * DT
        if abs(ks.twist.omega - v * c) < 1e-9:
            break
    return abs(ideal - ks.pose.theta)


def test_the_jamb_contact_reversal_is_outside_the_window() -> None:
    v, c_now = 1.5, -2.5
    lim = JACKAL.limits
    w = yaw_window(np.array([c_now, -1.0, 0.0, 2.2]), v, v * c_now, c_now, lim, JACKAL.model, DT, 0.15)
    assert w.tolist() == [True, True, False, False]
    # and what it would have cost: the heading lags by far more than the window allows
    assert _heading_lag(JACKAL, v, v * c_now, c_now, 2.2) > 0.5


def test_a_slow_robot_may_take_any_arc() -> None:
    c = JACKAL.curvatures
    w = yaw_window(c, MIN_SPEED * 0.9, 1.0, 0.0, JACKAL.limits, JACKAL.model, DT, 0.15)
    assert w.all()


def test_braking_widens_the_window() -> None:
    # at 2 m/s and ω = 0, an arc whose yaw rate is just out of reach at full speed is reachable at
    # the speed the robot has after braking for one period (the speed controller may brake)
    lim = JACKAL.limits
    dw = math.sqrt(2 * lim.max_alpha * 0.15)
    v = 2.0
    v_lo = v - lim.max_decel * DT
    c = (dw + 1e-3) / v_lo  # out of reach even after braking
    assert not yaw_window(np.array([c]), v, 0.0, 0.0, lim, JACKAL.model, DT, 0.15)[0]
    c = (dw - 1e-3) / v_lo
    assert v * c - 0.0 > dw  # out of reach at the current speed...
    assert yaw_window(np.array([c]), v, 0.0, 0.0, lim, JACKAL.model, DT, 0.15)[0]  # ...not after braking


@settings(max_examples=200, deadline=None)
@given(
    v=st.floats(MIN_SPEED, 2.0),
    c_now=st.floats(-2.5, 2.5),
    slip=st.floats(0.05, 0.4),
    kind=st.sampled_from(["jackal", "spot", "f110"]),
)
def test_every_arc_in_the_window_is_reached_within_the_slip(
    v: float, c_now: float, slip: float, kind: str
) -> None:
    spec = {"jackal": JACKAL, "spot": SPOT, "f110": F110}[kind]
    lim = spec.limits
    v = min(v, lim.max_speed)
    c_now = max(-lim.max_curvature, min(lim.max_curvature, c_now))
    omega = v * c_now
    if abs(omega) > lim.max_omega:
        omega = math.copysign(lim.max_omega, omega)
        c_now = omega / v
    w = yaw_window(spec.curvatures, v, omega, c_now, lim, spec.model, DT, slip)
    assert w.any()  # the arc nearest the current one is always in reach
    for c in spec.curvatures[w]:
        if abs(v * c) > lim.max_omega:
            continue  # the speed controller slows for these; the yaw rate is then clipped
        # the discrete ramp lags by at most one period's worth of mismatch more than the continuous one
        rate = lim.max_alpha if spec.model is not KinematicModel.ACKERMANN else v * lim.max_curvature_rate
        tol = math.sqrt(2 * rate * slip) * DT + 1e-9
        # full speed is the worst case (braking only shrinks the mismatch)
        if abs(v * c - omega) <= math.sqrt(2 * rate * slip):
            assert _heading_lag(spec, v, omega, c_now, float(c)) <= slip + tol


def test_decide_keeps_to_the_window_at_speed() -> None:
    # a Jackal at 1.5 m/s curving hard left in a wide room, with its carrot hard right
    w = _world("intersection")
    v, c_now = 1.5, 2.5
    own = RobotState("r0", Pose(0.0, 0.0, 0.0), Twist(v, 0.0, v * c_now), JACKAL.footprint, 2.0)
    obs = Observation(0.0, own, (), (0.0, -4.0), JACKAL, w, DT)
    _, mem = decide(obs, Memory())
    assert mem.status == "goto"
    window = yaw_window(JACKAL.curvatures, v, v * c_now, c_now, JACKAL.limits, JACKAL.model, DT, 0.15)
    assert window[int(np.argmin(np.abs(JACKAL.curvatures - mem.last_curvature)))]
    assert mem.last_curvature > 0.5  # it keeps turning left for now rather than reversing at once


@given(
    v=st.floats(0.0, 2.0),
    c=st.lists(st.floats(-2.5, 2.5), min_size=1, max_size=8),
    a_lat=st.floats(0.5, 8.0),
)
def test_the_lateral_window_keeps_arcs_within_the_limit_after_one_braking_period(
    v: float, c: list[float], a_lat: float
) -> None:
    lim = replace(JACKAL.limits, max_lateral_accel=a_lat)
    curv = np.array(c)
    mask = lateral_window(curv, v, lim, DT)
    v_lo = max(v - lim.max_decel * DT, 0.0)
    assert np.array_equal(mask, v_lo**2 * np.abs(curv) <= a_lat)
    # an arc the window keeps can be driven within the limit at some speed reachable next period
    for k in np.flatnonzero(mask):
        assert min(v, lateral_speed_limit(float(curv[k]), lim)) >= v_lo - 1e-9
    # without the limit every arc is in
    assert lateral_window(curv, v, replace(lim, max_lateral_accel=None), DT).all()
    assert math.isinf(lateral_speed_limit(1.0, replace(lim, max_lateral_accel=None)))


def test_the_jackal_config_limits_lateral_acceleration() -> None:
    # the doorway 10, trial 11 contact of a0bfbc1: 4 rad/s arcs at 1.8 m/s (7 m/s²)
    assert JACKAL.limits.max_lateral_accel == 3.0
    assert SPOT.limits.max_lateral_accel is None  # 1 m/s at 1 rad/s: 1 m/s² at most anyway


def test_decide_drives_its_arcs_within_the_lateral_limit() -> None:
    # a Jackal in the open middle of the intersection, at 300 random speeds, yaw rates and goals
    # (without the speed limit on sharp arcs, 15 of the 186 that drive exceed 3 m/s²)
    w = _world("intersection")
    a_lat = JACKAL.limits.max_lateral_accel
    assert a_lat is not None
    rng = np.random.default_rng(0)
    driven = 0
    for _ in range(300):
        v, omega = rng.uniform(0.0, 2.0), rng.uniform(-4.0, 4.0)
        goal = (float(rng.uniform(-6.0, 6.0)), float(rng.uniform(-6.0, 6.0)))
        own = RobotState("r0", Pose(0.0, 0.0, 0.0), Twist(v, 0.0, omega), JACKAL.footprint, 2.0)
        cmd, mem = decide(Observation(0.0, own, (), goal, JACKAL, w, DT), Memory())
        if mem.status == "goto":
            driven += 1
            assert abs(cmd.vx * cmd.omega) <= a_lat + 1e-9, (v, omega, goal, cmd)
    assert driven > 100


@pytest.mark.parametrize(
    ("scenario", "n", "trial"), [("doorway", 10, 10), ("intersection", 7, 13), ("doorway", 10, 11)]
)
def test_trials_that_left_their_checked_arc_at_speed_no_longer_touch(
    scenario: str, n: int, trial: int
) -> None:
    # the two contacts of the 7bdec84 evaluation: both the planner asking for a yaw rate the Jackal
    # could not reach at 1.5-2 m/s; and the one of a0bfbc1 (doorway 10, trial 11): a Jackal at
    # 1.8 m/s on 4 rad/s arcs (7 m/s² lateral) found every arc too short to stop on, and braked
    # along a sharp arc the other way into the lower jamb
    m, _ = run_trial(RunSpec(scenario, n, trials=25, seed=1), trial)
    assert m["collisions"] == 0
    assert m["success"] == 1.0
