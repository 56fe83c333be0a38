# Clearpath Jackal J100 on ROS 2 (Humble/Jazzy Clearpath stack), driven without ROS installed here:
# zenoh-bridge-ros2dds runs on the robot and maps /j100_0000/cmd_vel to the Zenoh key
# j100_0000/cmd_vel (raw CDR). See README "Clearpath Jackal" for the robot-side setup.
# Units: metres, seconds, radians. Limits are the Clearpath ROS 2 controller limits.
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
  margin_speed: 0.5         # m/s inside the obstacle margin, rising to max_speed at its edge: a real
                            # localizer's error must not meet a jamb at 2 m/s (README, known gaps)
  brake_arc: clear           # with no room to stop, brake along the clearest arc, not a sharp turn
localization: {source: odometry}   # the pose is the robot's EKF odometry (odom frame)
driver:
  name: jackal
  transport: zenoh
  namespace: j100_0000      # REQUIRED: the robot's namespace (robot.yaml serial_number); never empty
  cmd_topic: cmd_vel        # twist_mux input /j100_0000/cmd_vel
  msg_type: Twist           # Humble: Twist; Jazzy: TwistStamped
  odom_topic: platform/odom/filtered   # EKF (wheels + IMU); raw wheel odometry: platform/odom
  rate_hz: 20               # re-send rate (Hz, ≥ 10): twist_mux timeout 0.5 s, cmd_vel_timeout 0.25 s
  deadman_s: 0.5            # zero velocity this long after the planner's last command (s)
  odom_timeout_s: 0.5       # read() raises DriverTimeout on older odometry (s)
  # The daemon's Zenoh session is used when it passes one; otherwise the driver opens its own,
  # connected to the robot's bridge (a router on tcp 7447; Jackal wired IP 192.168.131.1):
  connect: [tcp/192.168.131.1:7447]
  # zenoh_config: configs/zenoh/client-router.json5   # or a full JSON5 config for that session
