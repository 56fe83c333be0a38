# F1/10 car (UT Automata build) on the real VESC: the f110 driver over USB serial.
# Same robot as f110.yaml; only localization and the driver differ. Units: metres, seconds, radians.
# Run: agentd start --config configs/robots/f110-vesc.yaml --set driver.port=/dev/ttyACM0 ...
kind: f110
footprint: {length: 0.53, width: 0.24, base_link_offset: 0.0}
kinematics:
  model: ackermann
  wheelbase: 0.324          # m
  steering_preset: ut-automata   # servo = −0.9015·δ + 0.5, clip 0.05–0.95 → curvature limit ≈ 1.68 1/m
  max_curvature_rate: 8.0   # (1/m)/s
limits:
  max_speed: 1.5            # m/s → at most 5356·1.5 + 180 = 8214 erpm
  max_accel: 6.0            # m/s²
  max_decel: 6.0            # m/s²
  max_omega: 4.0            # rad/s
  max_alpha: 20.0           # rad/s²
planner:
  obstacle_margin: 0.08     # m
  carrot_dist: 1.5
  keep_path_margin: 0.0     # m; a searched path is dropped only for a robot stopped within obstacle_margin of it
priority:
  path_headway_s: 0.2       # s between cars at a tight gap (on a searched path), beyond a body length
  approach_gain: 4.0        # 1/s: there, a car early for its turn holds back while far, to cross at full speed
  headway_from: pass        # the headway behind the car ahead runs from when it passed the gap
  gate_release: predicted   # let in once the car ahead will be through first (on a searched path)
localization: {source: odometry}   # pose = integrated VESC odometry, starting at (0, 0, 0) on open
driver:
  name: f110
  port: /dev/ttyACM0        # the VESC's USB CDC port (see README "F1/10 (VESC)"; a udev symlink is better)
  baud: 115200
  # preset: ut-automata     # default: kinematics.steering_preset; sets erpm and servo mappings
  # erpm_gain: 5356         # individual overrides (erpm per m/s, erpm_offset, erpm_max,
  # servo_offset: 0.5       #   servo_gain, servo_offset, servo_min, servo_max): trim the servo centre here
  deadman_s: 0.5            # no command for 0.5 s → zero speed, centred servo
  loop_hz: 20               # command loop: re-send, ALIVE, GET_VALUES
  reconnect_s: 0.5          # retry period while the port is gone
