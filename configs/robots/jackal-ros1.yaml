# Clearpath Jackal on ROS 1 (Noetic), driven through rosbridge (websocket JSON) with roslibpy:
#   on the robot:  sudo apt install ros-noetic-rosbridge-server
#                  roslaunch rosbridge_server rosbridge_websocket.launch   # port 9090
#   here:          pip install 'agentd[ros1]'
# Units: metres, seconds, radians.
kind: jackal
footprint: {length: 0.5, width: 0.43}
kinematics:
  model: differential
  max_curvature: 2.5        # 1/m
limits:
  max_speed: 2.0            # m/s
  max_accel: 2.0            # m/s²
  max_decel: 4.0            # m/s²
  max_omega: 4.0            # rad/s
  max_alpha: 25.0           # rad/s²
  max_lateral_accel: 3.0     # m/s², v·|ω| on the arcs it drives (7 m/s² swings at 1.8 m/s hit a door jamb)
planner:
  obstacle_margin: 0.1
  carrot_dist: 1.0
  margin_speed: 0.5         # m/s inside the obstacle margin, rising to max_speed at its edge: a real
                            # localizer's error must not meet a jamb at 2 m/s (README, known gaps)
  brake_arc: clear           # with no room to stop, brake along the clearest arc, not a sharp turn
localization: {source: odometry}
driver:
  name: jackal
  transport: rosbridge
  host: 192.168.131.1       # the robot's rosbridge_server (one websocket per robot)
  port: 9090
  ros_version: 1            # message types geometry_msgs/Twist, nav_msgs/Odometry
  # A stock ROS 1 Jackal's topics are not namespaced (/cmd_vel, /odometry/filtered): "/" says so
  # explicitly (accepted for rosbridge only: the websocket already identifies the robot). Use the
  # robot's namespace if it has one.
  namespace: "/"
  cmd_topic: cmd_vel        # twist_mux input (timeout 0.5 s) → jackal_velocity_controller (0.25 s)
  odom_topic: odometry/filtered   # robot_localization EKF (wheels + IMU)
  rate_hz: 20
  deadman_s: 0.5
