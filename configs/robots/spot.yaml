# Boston Dynamics Spot: legged, holonomic body velocity (v_x, v_y, ω) through the bosdyn SDK.
# Kept to ≤ 1.0 m/s and ≤ 1.0 m/s² (the SDK itself limits acceleration to 4 m/s²).
kind: spot
footprint: {length: 1.1, width: 0.5}
kinematics:
  model: holonomic
  max_curvature: 2.5        # 1/m
limits:
  max_speed: 1.0            # m/s
  max_accel: 1.0            # m/s²
  max_decel: 1.0            # m/s²
  max_omega: 1.0            # rad/s
  max_alpha: 2.0            # rad/s²
  max_lateral_speed: 0.5    # m/s
planner:
  obstacle_margin: 0.1
  # a 1.1 m body with 0.15 m to spare each side in a 1 m doorway must line up with the path before
  # it, not aim a straight shot at the carrot and reach the opening at an angle
  weights: {path_align: 0.3}
  # and near a gap with walls within 0.25 m beyond its half-width plus margin (a 1 m door leaves
  # it 0.15 m) it lines up and searches a path through, forward and backing, as the car does
  # (agentd.manoeuvre): on arcs alone it came to the door at an angle, at the mouth or pressed to
  # the wall beside it, and could not turn in time (mixed doorway 3 and 6 at f928aec: jamb contacts
  # and deadlocks)
  line_up_slack: 0.25
  # its yaw rate follows an arc only at max_alpha: drive slowly enough that it does so within 0.3 m
  turn_lag: 0.3
  # that speed limit already keeps it on the arcs it checks; the dynamic window on top of it (the
  # arcs reachable with ≤ 0.15 rad of heading lag: ±0.77 rad/s of yaw rate at 2 rad/s²) left it
  # too little to line up for the doorway (mixed doorway 3, trial 17: stuck before the wall)
  yaw_slip: null
localization: {source: exact}
driver: {name: loopback}
