# Clearpath Jackal: differential drive with point turns, commanded through cmd_vel.
# Limits are the Clearpath ROS 2 controller limits. Units: metres, seconds, radians.
kind: jackal
footprint: {length: 0.5, width: 0.43}
kinematics:
  model: differential
  max_curvature: 2.5        # 1/m, sharpest arc the local planner samples (point turns beyond)
limits:
  max_speed: 2.0            # m/s
  max_accel: 2.0            # m/s²
  max_decel: 4.0            # m/s²
  max_omega: 4.0            # rad/s
  max_alpha: 25.0           # rad/s² (jackal_control: angular max_acceleration 25)
  max_lateral_accel: 3.0     # m/s², v·|ω| on the arcs it drives (7 m/s² swings at 1.8 m/s hit a door jamb)
planner:
  obstacle_margin: 0.1
  carrot_dist: 1.0
localization: {source: exact}
driver: {name: loopback}
