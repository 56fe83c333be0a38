"""The dynamic window over arcs: which sampled curvatures the robot can actually follow from here.

The rollouts check constant-curvature arcs from the current pose, as if the yaw rate jumped to the
arc's ``v·c`` at once. It cannot: a differential-drive or holonomic robot's yaw rate ramps at
``max_alpha`` (rad/s²), a car's curvature at ``max_curvature_rate`` ((1/m)/s, its steering servo).
While it ramps, the robot keeps turning the old way and leaves the arc that was checked. Pick a
sharp arc one way at speed and the other way a cycle later, and the robot drives somewhere no
rollout looked at (into a door jamb).

The window keeps the arcs whose ramp costs at most ``slip`` radians of heading. The yaw rate
mismatch Δω ramps out at rate a, so the heading lags by Δω²/(2a) by the time the arc's yaw rate
is reached:

* differential / holonomic: a = max_alpha and Δω = |v'·c − ω|, v' anywhere between the speed after
  one period of full braking and the current speed (the speed controller may brake);
* Ackermann: the curvature ramps at r = max_curvature_rate, so a = v·r and Δω = v·|c − κ|, which
  gives |c − κ| ≤ sqrt(2·r·slip / v).

A robot with a ``max_lateral_accel`` a_lat (m/s²) also leaves out the arcs it could not drive
within it even after one period of full braking: v'²·|c| > a_lat with v' = v − max_decel·dt
(:func:`lateral_window`). At 1.8 m/s a Jackal otherwise picks 4 rad/s arcs (7 m/s²) and, a cycle
later, finds every arc too short to stop on.

Below ``min_speed`` (m/s) every arc is in the yaw window: the robot is starting, creeping or turning in
place (the planner settles the yaw rate before it drives off), and it travels too little while the
yaw rate ramps to matter.
"""

from __future__ import annotations

import math

import numpy as np

from agentd.core.types import KinematicModel, Limits

MIN_SPEED = 0.3  # m/s


def yaw_window(
    curvature: np.ndarray,
    v: float,
    omega: float,
    kappa: float,
    lim: Limits,
    model: KinematicModel,
    dt: float,
    slip: float,
    min_speed: float = MIN_SPEED,
) -> np.ndarray:
    """Boolean mask over ``curvature`` (1/m): the arcs reachable within ``slip`` rad of heading lag.

    ``v``: forward speed (m/s), ``omega``: yaw rate (rad/s, positive left), ``kappa``: a car's current
    steering curvature (1/m; ignored for other models), ``dt``: the control period (s)."""
    if v < min_speed:
        return np.ones(curvature.shape, dtype=bool)
    if model is KinematicModel.ACKERMANN:
        dk = math.sqrt(2.0 * lim.max_curvature_rate * slip / v)
        return np.abs(curvature - kappa) <= dk
    dw = math.sqrt(2.0 * lim.max_alpha * slip)
    v_lo = max(v - lim.max_decel * dt, 0.0)
    e_hi = v * curvature - omega
    e_lo = v_lo * curvature - omega
    mismatch = np.where(e_hi * e_lo <= 0.0, 0.0, np.minimum(np.abs(e_hi), np.abs(e_lo)))
    return mismatch <= dw


def lateral_window(curvature: np.ndarray, v: float, lim: Limits, dt: float) -> np.ndarray:
    """Boolean mask over ``curvature`` (1/m): the arcs whose centripetal acceleration fits within
    ``lim.max_lateral_accel`` (m/s²) at the speed ``v`` (m/s) leaves after one period ``dt`` (s) of
    full braking. Every arc when the robot has no such limit."""
    a_lat = lim.max_lateral_accel
    if a_lat is None:
        return np.ones(curvature.shape, dtype=bool)
    v_lo = max(v - lim.max_decel * dt, 0.0)
    return v_lo * v_lo * np.abs(curvature) <= a_lat


def lateral_speed_limit(curvature: float, lim: Limits) -> float:
    """The highest speed (m/s) at which an arc of ``curvature`` (1/m) keeps v²·|c| ≤ max_lateral_accel
    (inf without that limit, or on a straight arc)."""
    a_lat = lim.max_lateral_accel
    if a_lat is None or abs(curvature) < 1e-9:
        return math.inf
    return math.sqrt(a_lat / abs(curvature))
