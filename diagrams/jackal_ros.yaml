# CLUE on a real Clearpath Jackal over rosbridge (docs/hardware.md). The navigation
# systems are the simulation's; only the world side is swapped for the robot's topics.
# Check every topic, frame and the camera mount against your robot before a run:
#   ros2 topic list; ros2 run tf2_ros tf2_echo base_link camera_color_optical_frame
name: clue_jackal_ros
method: clue
target: toilet
seed: 0
schedule: {period: 0.4}
max_steps: 500
perception:
  backend: real               # the simulated backend needs a label image no robot has
  noise_scale: 0.0            # the camera's own noise is real: add none
  blip2_path: /models/blip2-itm-vit-g
  grounding_dino_path: /models/grounding-dino-tiny
  sam_path: ""
world:
  kind: ros
  ros:
    host: localhost           # the robot's address, where rosbridge_server listens
    port: 9090
    odom_frame: odom
    base_frame: base_link
    topics:
      color_image: /camera/color/image_raw
      depth_image: /camera/aligned_depth_to_color/image_raw   # pixel-aligned with colour
      camera_info: /camera/color/camera_info
      odometry: /odometry/filtered                            # the Jackal's EKF output
      cmd_vel: /cmd_vel
    depth_encoding: 16UC1     # RealSense: millimetres
    depth_range: [0.3, 5.0]
    camera:                   # X_BC of the optical frame in base_link, as measured
      xyz: [0.0, 0.0, 0.88]
      quaternion_xyzw: [-0.5, 0.5, -0.5, 0.5]
    realtime_rate: 1.0
    safety:
      max_speed: 0.5          # m/s
      max_yaw_rate: 1.57      # rad/s
      max_accel: 1.0          # m/s^2
      max_yaw_accel: 3.0      # rad/s^2
      sensor_timeout: 0.5     # s without a new frame: stop, end the run
      loop_timeout: 1.0       # s without a command from the loop: stop
      command_rate: 10.0      # Hz re-send of the latest command while fresh
