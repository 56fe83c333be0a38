"""The 1-D time-optimal speed controller never commands a speed it cannot brake from."""

from __future__ import annotations

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from agentd.planner.speed import margin_speed_limit, stopping_distance, time_optimal_speed

limits = st.tuples(
    st.floats(0.1, 3.0),  # v_max
    st.floats(0.2, 8.0),  # accel
    st.floats(0.2, 8.0),  # decel
    st.sampled_from([0.01, 0.025, 0.05, 0.1]),  # dt
)


@settings(max_examples=500, deadline=None)
@given(lim=limits, v_frac=st.floats(0.0, 1.5), slack=st.floats(0.0, 10.0))
def test_never_commands_a_speed_it_cannot_brake_from(lim, v_frac: float, slack: float) -> None:
    v_max, accel, decel, dt = lim
    v = v_frac * v_max
    dist = stopping_distance(v, decel) + slack  # the robot can stop in time now
    cmd = time_optimal_speed(v, dist, v_max, accel, decel, dt)
    travelled = cmd * dt  # zero-order hold over the period, as the simulator integrates
    assert travelled + stopping_distance(cmd, decel) <= dist + 1e-9
    assert cmd >= 0.0
    assert cmd - v <= accel * dt + 1e-12  # within the acceleration limit
    assert v - cmd <= decel * dt + 1e-12  # within the deceleration limit
    if v <= v_max:
        assert cmd <= v_max + 1e-12


@settings(max_examples=200, deadline=None)
@given(lim=limits, dist0=st.floats(0.05, 8.0))
def test_closed_loop_stops_before_obstacle(lim, dist0: float) -> None:
    """Driving at a fixed obstacle with the controller in the loop never passes it."""
    v_max, accel, decel, dt = lim
    assume(dist0 > 0)
    v, left = 0.0, dist0
    for _ in range(5000):
        cmd = time_optimal_speed(v, left, v_max, accel, decel, dt)
        left -= cmd * dt
        v = cmd
        assert left >= -1e-9
        if v == 0.0 and left < 1e-3:
            break
    assert v <= 1e-9 or left > 0


def test_phases_accelerate_cruise_brake() -> None:
    dt, a, d = 0.025, 2.0, 4.0
    assert time_optimal_speed(0.0, 10.0, 2.0, a, d, dt) == pytest.approx(a * dt)  # accelerate
    assert time_optimal_speed(2.0, 10.0, 2.0, a, d, dt) == pytest.approx(2.0)  # cruise at v_max
    assert time_optimal_speed(2.0, 0.5, 2.0, a, d, dt) == pytest.approx(2.0 - d * dt)  # brake
    assert time_optimal_speed(1.0, 0.0, 2.0, a, d, dt) == pytest.approx(1.0 - d * dt)  # nothing left
    # above v_max (e.g. σ just lowered the cap): slow down at the deceleration limit
    assert time_optimal_speed(2.0, 10.0, 1.0, a, d, dt) == pytest.approx(2.0 - d * dt)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-0.5, 2.0),
    st.floats(0.0, 0.5),
    st.floats(0.05, 3.0),
    st.floats(0.1, 3.0),
)
def test_the_margin_speed_limit_rises_with_clearance_from_v_low_to_v_high(
    clearance: float, margin: float, v_low: float, v_high: float
) -> None:
    lim = margin_speed_limit(clearance, margin, v_low, v_high)
    assert min(v_low, v_high) - 1e-12 <= lim <= v_high + 1e-12
    if margin == 0.0 or clearance >= margin:
        assert lim == v_high
    # deeper into the margin band never allows more speed
    assert margin_speed_limit(clearance - 0.01, margin, v_low, v_high) <= lim + 1e-12


def test_the_margin_speed_limit_at_its_ends() -> None:
    assert margin_speed_limit(0.0, 0.1, 0.5, 2.0) == 0.5
    assert margin_speed_limit(-0.02, 0.1, 0.5, 2.0) == 0.5  # inside the body: the floor
    assert margin_speed_limit(0.05, 0.1, 0.5, 2.0) == pytest.approx(1.25)
    assert margin_speed_limit(0.1, 0.1, 0.5, 2.0) == 2.0
    assert margin_speed_limit(0.0, 0.1, 3.0, 2.0) == 2.0  # a floor above the top speed: the top speed
