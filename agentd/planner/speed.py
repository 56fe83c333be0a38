"""The 1-D time-optimal speed controller (graph_navigation's Run1DTimeOptimalControl).

Given the current forward speed v ≥ 0 (m/s), the distance left along the chosen arc (m) and the
limits, choose the next speed command for one control period ``dt`` (s): accelerate if, after one
more step of acceleration, the robot could still brake to a stop within the distance left;
otherwise cruise if it could after a cruise step; otherwise brake. Above ``v_max`` it slows down at
the deceleration limit.

Invariant (tested as a property): if the robot can stop within the distance left now
(v²/2d ≤ dist), then after executing the command for one period it still can
(v_cmd·dt + v_cmd²/2d ≤ dist).
"""

from __future__ import annotations


def time_optimal_speed(
    v: float, dist_left: float, v_max: float, accel: float, decel: float, dt: float
) -> float:
    """Next forward speed command (m/s), in [0, max(v, v_max)] and within one step of v."""
    v = max(v, 0.0)
    dv_a = accel * dt
    dv_d = decel * dt
    if dist_left <= 0.0:
        return max(0.0, v - dv_d)
    if v > v_max:
        return (
            max(v_max, v - dv_d)
            if _can_stop(max(v_max, v - dv_d), v, dist_left, decel, dt)
            else max(0.0, v - dv_d)
        )
    v_acc = min(v_max, v + dv_a)
    if v_acc > v and _can_stop(v_acc, v, dist_left, decel, dt):
        return v_acc
    if _can_stop(v, v, dist_left, decel, dt):
        return v
    return max(0.0, v - dv_d)


def margin_speed_limit(clearance: float, margin: float, v_low: float, v_high: float) -> float:
    """Speed limit (m/s) on an arc whose clearance (m, from the physical footprint's side to the
    nearest obstacle point along it) is ``clearance``: ``v_low`` at no clearance, rising linearly to
    ``v_high`` at ``margin`` (m) and beyond, so that a robot slows the deeper it drives into its
    margin band. Never below ``min(v_low, v_high)``; ``v_high`` with no margin."""
    if margin <= 0.0 or clearance >= margin:
        return v_high
    low = min(v_low, v_high)
    return low + (v_high - low) * max(clearance, 0.0) / margin


def _can_stop(v_next: float, v: float, dist_left: float, decel: float, dt: float) -> bool:
    """After holding v_next for one period, can the robot still stop within ``dist_left``?

    The period is modelled as a zero-order hold (the simulator's model: the new speed applies for
    the whole period), which over-estimates the distance of a robot that ramps up to v_next and
    equals it for one that ramps down at the deceleration limit, so the check is conservative for
    both."""
    return v_next * dt + v_next * v_next / (2.0 * decel) <= dist_left


def stopping_distance(v: float, decel: float) -> float:
    """Distance (m) to stop from speed v (m/s) at deceleration ``decel`` (m/s²)."""
    return v * v / (2.0 * decel)
