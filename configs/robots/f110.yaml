# F1/10 car (UT Automata build): Ackermann steering, VESC motor controller over USB serial.
# Units: metres, seconds, radians. Every key is validated; unknown keys are errors.
kind: f110
footprint: {length: 0.53, width: 0.24, base_link_offset: 0.0}
kinematics:
  model: ackermann
  wheelbase: 0.324          # m
  steering_preset: ut-automata   # servo range → curvature limit tan(δmax)/wheelbase ≈ 1.68 1/m
  max_curvature_rate: 8.0   # (1/m)/s, how fast the servo sweeps the curvature
limits:
  max_speed: 1.5            # m/s, the paper's runs
  max_accel: 6.0            # m/s²
  max_decel: 6.0            # m/s²
  max_omega: 4.0            # rad/s
  max_alpha: 20.0           # rad/s²
planner:
  obstacle_margin: 0.08     # m; 0.24 + 2·0.08 = 0.40 m passes the 0.5 m lab doorway
  carrot_dist: 1.5
  keep_path_margin: 0.0     # m; a searched path is dropped only for a robot stopped within obstacle_margin of it
priority:
  path_headway_s: 0.2       # s between cars at a tight gap (on a searched path), beyond a body length
  approach_gain: 4.0        # 1/s: there, a car early for its turn holds back while far, to cross at full speed
  headway_from: pass        # the headway behind the car ahead runs from when it passed the gap
  gate_release: predicted   # let in once the car ahead will be through first (on a searched path)
localization: {source: exact}
driver: {name: loopback}
