# Boston Dynamics Spot, driven for real through the bosdyn SDK (pip install 'agentd[spot]').
# Same body and limits as spot.yaml; the driver talks to the robot at `hostname` (192.168.80.3 is
# Spot's address on its own Wi-Fi access point; 10.0.0.3 on the rear Ethernet port).
# Credentials come ONLY from the environment: BOSDYN_CLIENT_USERNAME / BOSDYN_CLIENT_PASSWORD.
# The E-Stop is the tablet's (estop: external); release it there and let go of the lease first.
kind: spot
footprint: {length: 1.1, width: 0.5}
kinematics:
  model: holonomic
  max_curvature: 2.5        # 1/m
limits:
  max_speed: 1.0            # m/s (also sent to the robot as MobilityParams.vel_limit)
  max_accel: 1.0            # m/s²
  max_decel: 1.0            # m/s²
  max_omega: 1.0            # rad/s
  max_alpha: 2.0            # rad/s²
  max_lateral_speed: 0.5    # m/s
# The planner as in spot.yaml (the settings measured in simulation; see the comments there).
planner:
  obstacle_margin: 0.1
  weights: {path_align: 0.3}
  line_up_slack: 0.25
  turn_lag: 0.3
  yaw_slip: null
# Spot's odometry (odom frame), relative to the body pose at open: the daemon composes it with the
# robot's start pose in the map.
localization: {source: odometry}
driver:
  name: spot
  hostname: 192.168.80.3
  estop: external           # 'own': register our own E-Stop endpoint (only with the motors off)
  deadman_s: 0.6            # s without a command → explicit stop_command
  command_end_s: 0.6        # s each velocity command lives on the robot (≤ 0.6, ≤ deadman_s)
  resend_hz: 5              # Hz re-send of the current command (≥ 3)
  stand_on_open: true
  sit_on_close: true        # close(): stop, sit, then safe power off (motors off)
  power_off_on_close: true
  body_frame: body          # frame of the velocity command: body or flat_body
