# An example robot cell: UR10e + Robotiq 2F-85 (URCap) + Orbbec Femto Mega on the wrist, as in the paper.
# Copy it, then replace every value with your cell's (addresses, serial, TCP, payload, table frame, joints).
# Units: metres, seconds, degrees. Check it with: visograsp robot check --cell cells/my_cell.yaml
# The table frame and joints below match the PyBullet cell (robot base 0.75 m behind the table centre,
# turned 180 deg about z).
name: example-ur10e-2f85-femto
robot:
  model: ur10e
  host: 192.168.1.10               # the UR controller (RTDE, ports 30004 and 50002 for ur-rtde's script)
  T_flange_tcp:                    # TCP between the 2F-85 fingertips; measure on your gripper + coupling
    xyz_m: [0.0, 0.0, 0.174]
    rpy_deg: [0.0, 0.0, 0.0]
  payload:
    mass_kg: 1.3                   # 2F-85 + coupling + camera + bracket
    cog_m: [0.0, 0.0, 0.06]        # in the flange frame
  watchdog_hz: 2.0                 # the arm stops if the PC stops polling it for 0.5 s (null: off)
gripper:
  port: 63352                      # the Robotiq gripper URCap's socket on the controller (host: the robot's)
  speed: 128                       # SPE 0..255
  calibration:                     # read POS with `visograsp gripper --host H status` fully open / closed
    open_position: 0
    closed_position: 227
    open_width_m: 0.085
    closed_width_m: 0.0
camera:
  model: femto_mega                # femto_mega (pyorbbecsdk2) or realsense (pyrealsense2)
  serial: null                     # the serial number; null takes the only camera connected
  width: 640
  height: 480
  fps: 30
  max_frame_age_s: 0.5             # an older latest frame is a stalled camera: the arm stops
hand_eye: null                     # e.g. hand_eye.yaml next to this file, from `visograsp calibrate hand-eye`
T_base_table:                      # the table frame (table-top centre, z up) in the robot base frame
  xyz_m: [-0.75, 0.0, 0.0]
  rpy_deg: [0.0, 0.0, 180.0]
workspace:                         # in the table frame; the TCP never leaves this box
  min_m: [-0.45, -0.45, 0.005]
  max_m: [0.45, 0.45, 0.75]
  center_m: [0.0, 0.0, 0.0]        # the views aim here
limits:
  max_tcp_speed_mps: 0.25
  max_tcp_acceleration_mps2: 0.8
  max_tcp_angular_speed_radps: 0.8
  max_joint_speed_radps: 1.0
  max_joint_acceleration_radps2: 1.5
  # elbow (3rd) >= 12 deg: elbow-up only, so the forearm never swings down into the clutter (as in simulation)
  joint_min_deg: [-200.0, -180.0, 12.0, -360.0, -270.0, -360.0]
  joint_max_deg: [160.0, 0.0, 160.0, 90.0, 90.0, 360.0]
joints:
  home_deg: [0.0, -68.8, 91.7, -112.9, -90.0, 0.0]
  start_view_deg: [-26.1, -103.9, 147.6, -175.6, -71.8, -19.1]
