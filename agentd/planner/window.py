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

Below ``min_speed`` (m/s) every arc is in the window: the robot is starting, creeping or turning in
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
